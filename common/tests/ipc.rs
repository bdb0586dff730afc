//! The pipeline transport on real iceoryx2 shared memory: frames arrive whole and in order,
//! bad frames are refused with the reason, runs stay apart, and no wait outlives its deadline.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rewsac_common::ipc::{
    Channel, Endpoint, FrameHeader, IpcError, Stamp, Topology, ipc_times, run_tag,
};
use rewsac_common::pipeline::cleanup::{self, RemovedOnDrop};

/// A topology of its own for each test: its own shared-memory prefix and a run id unique to
/// this process; with the guard that removes the prefix's files when the test ends.
fn topology(test: &str, run_id: &str, deadline_ms: u64) -> (Topology, RemovedOnDrop) {
    let prefix = format!("rwtest_{test}_{}_", std::process::id());
    let topology = Topology {
        run_id: format!("{run_id}-{}", std::process::id()),
        actors: 2,
        max_staleness: 0,
        deadline: Duration::from_millis(deadline_ms),
        shm_prefix: Some(prefix.clone()),
    };
    (topology, RemovedOnDrop(prefix))
}

/// The suite's own services leave nothing in /dev/shm or iceoryx2's directories.
#[test]
fn a_test_leaves_no_shared_memory() {
    let prefix = {
        let (topo, leaves) = topology("leaves", "run-leaves", 300);
        let node = endpoint("learner", &topo);
        let publisher = node.publisher::<f32>(Channel::Weights, 4, 0).unwrap();
        publisher.send(Stamp { version: 1, iteration: 1, rows: 1 }, &[1.0; 4]).unwrap();
        assert!(!cleanup::files_with_prefix(&leaves.0).is_empty(), "the services made files");
        drop(publisher);
        drop(node);
        leaves.0.clone()
    };
    assert_eq!(cleanup::files_with_prefix(&prefix), Vec::<std::path::PathBuf>::new());
}

fn endpoint(role: &str, topology: &Topology) -> Endpoint {
    Endpoint::new(role, topology.clone(), Arc::new(AtomicBool::new(false))).unwrap()
}

#[test]
fn frames_arrive_whole_and_in_order_across_threads() {
    let (topo, _leaves) = topology("order", "run-order", 10_000);
    let receiver = endpoint("learner", &topo);
    let sub = receiver.subscriber_of::<f32>(Channel::Real, 1).unwrap();
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let (made_tx, made_rx) = std::sync::mpsc::channel::<()>();
    let (connected_tx, connected_rx) = std::sync::mpsc::channel::<()>();
    let sender = std::thread::spawn({
        let topo = topo.clone();
        move || {
            let actor = endpoint("actor", &topo);
            let publisher = actor.publisher::<f32>(Channel::Real, 3 * 40, 1).unwrap();
            // The pipeline's start barrier: both ends connected before the first frame (a
            // subscriber not yet connected holds only a buffer's worth).
            made_tx.send(()).unwrap();
            connected_rx.recv().unwrap();
            publisher.connect().unwrap();
            for i in 0..40u64 {
                let payload: Vec<f32> = (0..3 * i).map(|j| (i * 1000 + j) as f32).collect();
                publisher
                    .send(Stamp { version: 7, iteration: i, rows: i.max(1) }, &payload)
                    .unwrap();
            }
            // A publisher's unread frames go with it: stay until they are read.
            done_rx.recv().unwrap();
        }
    });
    made_rx.recv().unwrap();
    sub.connect().unwrap();
    connected_tx.send(()).unwrap();
    for i in 0..40u64 {
        let frame = sub.recv().unwrap();
        let h = *frame.header();
        assert_eq!((h.iteration, h.version, h.producer), (i, 7, 1));
        assert_eq!((h.rows, h.width), (i.max(1), if i == 0 { 0 } else { 3 }));
        let expected: Vec<f32> = (0..3 * i).map(|j| (i * 1000 + j) as f32).collect();
        assert_eq!(frame.payload(), &expected[..]);
        if i > 0 {
            assert_eq!(frame.row(i as usize - 1), &expected[expected.len() - 3..]);
        }
    }
    done_tx.send(()).unwrap();
    sender.join().unwrap();
    assert!(sub.try_recv().unwrap().is_none());
}

#[test]
fn a_wait_ends_at_its_deadline_when_nothing_comes() {
    let (topo, _leaves) = topology("deadline", "run-deadline", 300);
    let node = endpoint("weight-meta", &topo);
    let sub = node.subscriber::<f32>(Channel::Critic).unwrap();
    let started = Instant::now();
    let err = sub.recv().err().unwrap();
    assert!(matches!(err, IpcError::Timeout { .. }), "{err}");
    assert!(started.elapsed() >= Duration::from_millis(300));
    assert!(err.to_string().contains(&format!("rewsac/{}/critic", topo.run_id)), "{err}");
}

#[test]
fn a_wait_ends_when_the_process_is_told_to_stop() {
    let (topo, _leaves) = topology("stop", "run-stop", 600_000);
    let stop = Arc::new(AtomicBool::new(false));
    let node = Endpoint::new("actor", topo, stop.clone()).unwrap();
    let sub = node.subscriber::<f32>(Channel::Policy).unwrap();
    let setter = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(100));
        stop.store(true, Ordering::Relaxed);
    });
    let err = sub.recv().err().unwrap();
    assert!(matches!(err, IpcError::Stopped { .. }), "{err}");
    setter.join().unwrap();
}

#[test]
fn runs_with_different_ids_do_not_meet() {
    let (run_a, _leaves) = topology("apart", "run-a", 300);
    let run_b = Topology { run_id: format!("{}-b", run_a.run_id), ..run_a.clone() };
    let (node_a, node_b) = (endpoint("learner", &run_a), endpoint("learner", &run_b));
    let sub_a = node_a.subscriber::<f32>(Channel::Weights).unwrap();
    let sub_b = node_b.subscriber::<f32>(Channel::Weights).unwrap();
    let publisher = node_a.publisher::<f32>(Channel::Weights, 4, 0).unwrap();
    publisher.send(Stamp { version: 1, iteration: 1, rows: 1 }, &[1.0, 2.0, 3.0, 4.0]).unwrap();
    assert_eq!(sub_a.recv().unwrap().payload(), &[1.0, 2.0, 3.0, 4.0]);
    assert!(matches!(sub_b.recv(), Err(IpcError::Timeout { .. })));
}

#[test]
fn bad_payloads_are_refused_before_sending() {
    let (topo, _leaves) = topology("refuse", "run-refuse", 300);
    let node = endpoint("learner", &topo);
    let publisher = node.publisher::<f32>(Channel::Policy, 4, 0).unwrap();
    let too_long = publisher.send(Stamp::default(), &[0.0; 5]).err().unwrap();
    assert!(matches!(too_long, IpcError::TooLong { len: 5, max: 4, .. }), "{too_long}");
    let ragged = publisher.send(Stamp { rows: 3, ..Stamp::default() }, &[0.0; 4]).err().unwrap();
    assert!(matches!(ragged, IpcError::Malformed { .. }), "{ragged}");
}

/// Writes one frame with a hand-made header on the channel's service, as a foreign or
/// faulty producer would; returns the publisher, which must outlive the frame's reading.
fn send_raw(topo: &Topology, channel: Channel, header: FrameHeader, payload: &[f32]) -> impl Sized {
    let mut config = Config::default();
    config.global.prefix = FileName::new(topo.shm_prefix.as_deref().unwrap().as_bytes()).unwrap();
    let node = NodeBuilder::new().config(&config).create::<ipc::Service>().unwrap();
    let qos = channel.qos(topo.actors, topo.max_staleness);
    let name = ServiceName::new(&channel.service_name(&topo.run_id, 0)).unwrap();
    let service = node
        .service_builder(&name)
        .publish_subscribe::<[f32]>()
        .user_header::<FrameHeader>()
        .history_size(qos.history)
        .subscriber_max_buffer_size(qos.buffer)
        .enable_safe_overflow(qos.overwrite_oldest)
        .max_publishers(qos.publishers)
        .max_subscribers(qos.subscribers)
        .max_nodes(qos.subscribers + qos.publishers)
        .open()
        .unwrap();
    let publisher =
        service.publisher_builder().initial_max_slice_len(payload.len()).create().unwrap();
    let mut sample = publisher.loan_slice_uninit(payload.len()).unwrap();
    *sample.user_header_mut() = header;
    sample.write_from_slice(payload).send().unwrap();
    (node, publisher)
}

#[test]
fn corrupted_foreign_and_ragged_frames_are_refused_with_the_reason() {
    let (topo, _leaves) = topology("forged", "run-forged", 300);
    let node = endpoint("learner", &topo);
    let sub = node.subscriber::<f32>(Channel::ImaginedTrain).unwrap();
    let payload = [1.0f32, 2.0, 3.0, 4.0];
    let good = FrameHeader {
        kind: Channel::ImaginedTrain.kind() as u32,
        run: run_tag(&topo.run_id),
        rows: 2,
        width: 2,
        checksum: rewsac_common::ipc::checksum(&payload),
        ..FrameHeader::default()
    };
    let cases = [
        (FrameHeader { checksum: good.checksum ^ 1, ..good }, "corrupted frame"),
        (FrameHeader { run: run_tag("another-run"), ..good }, "run tag"),
        (FrameHeader { kind: Channel::Real.kind() as u32, ..good }, "kind 1"),
        (FrameHeader { rows: 3, ..good }, "3 rows of 2"),
    ];
    for (header, reason) in cases {
        let _producer = send_raw(&topo, Channel::ImaginedTrain, header, &payload);
        let err = sub.recv().err().unwrap();
        assert!(err.to_string().contains(reason), "expected '{reason}' in: {err}");
    }
    let _producer = send_raw(&topo, Channel::ImaginedTrain, good, &payload);
    assert_eq!(sub.recv().unwrap().payload(), &payload);
}

#[test]
fn a_publisher_does_not_hang_on_a_subscriber_that_stopped_reading() {
    let (topo, _leaves) = topology("stuck", "run-stuck", 300);
    let node = endpoint("model-trainer", &topo);
    let stuck = node.subscriber::<f32>(Channel::ImaginedTrain).unwrap();
    let publisher = node.publisher::<f32>(Channel::ImaginedTrain, 1, 0).unwrap();
    let buffer = Channel::ImaginedTrain.qos(topo.actors, topo.max_staleness).buffer;
    // The subscriber reads once (which connects it), then never again.
    assert!(stuck.try_recv().unwrap().is_none());
    for i in 0..buffer as u64 {
        publisher.send(Stamp { iteration: i, ..Stamp::default() }, &[0.0]).unwrap();
    }
    let before = ipc_times();
    let started = Instant::now();
    let err = publisher.send(Stamp::default(), &[0.0]).err().unwrap();
    let took = started.elapsed();
    assert!(err.to_string().contains("stopped taking them"), "{err}");
    assert!(took >= Duration::from_millis(300));
    // The 300 ms are counted as blocked, not as the transport's own cost.
    let after = ipc_times();
    let blocked = after.blocked_s - before.blocked_s;
    assert!(blocked >= 0.3, "blocked {blocked} s of a send that took {took:?}");
    assert!(after.send_s - before.send_s < 0.3, "{before:?} -> {after:?}");
}
