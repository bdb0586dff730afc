//! The `real` intake on real iceoryx2 shared memory: the actors' rows come out in actor-id
//! order, and an actor that is faster than another cannot run ahead of the consumer by more
//! than its own service's buffer.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use rewsac_common::ipc::{Channel, Endpoint, Stamp, Topology};
use rewsac_common::pipeline::intake::RealIntake;
use rewsac_common::replay::Transition;
use rewsac_common::train::real_batch::RealBatch;

const ITERATIONS: u64 = 200;

/// Actor `actor`'s row of iteration `t`: its observation holds both, so the merged order
/// can be read back.
fn row(actor: u32, t: u64) -> RealBatch {
    let obs = [actor as f32, t as f32, 0.0];
    let mut rows = RealBatch::new(3, 1);
    let t = Transition {
        obs: &obs,
        action: &[0.5],
        reward: 1.0,
        next_obs: &obs,
        terminated: false,
        truncated: false,
    };
    rows.push(&t, 1.0);
    rows
}

#[test]
fn a_fast_actor_runs_ahead_by_its_buffer_at_most_and_rows_merge_in_actor_order() {
    let prefix = format!("rwtest_intake_{}_", std::process::id());
    let _leaves = rewsac_common::pipeline::cleanup::RemovedOnDrop(prefix.clone());
    let topology = Topology {
        run_id: format!("intake-{}", std::process::id()),
        actors: 2,
        max_staleness: 0,
        deadline: Duration::from_secs(20),
        shm_prefix: Some(prefix),
    };
    let buffer = Channel::Real.qos(topology.actors, topology.max_staleness).buffer as u64;
    let stop = Arc::new(AtomicBool::new(false));
    let consumer = Endpoint::new("learner", topology.clone(), stop.clone()).unwrap();
    let mut intake = RealIntake::new(&consumer, 2, 3, 1).unwrap();
    // The iteration the consumer is receiving: an actor's lead is measured against it.
    let receiving = Arc::new(AtomicU64::new(0));
    let (made_tx, made_rx) = mpsc::channel();
    let mut connected = Vec::new();
    let actors: Vec<_> = (0..2u32)
        .map(|actor| {
            let (topology, stop, receiving, made_tx) =
                (topology.clone(), stop.clone(), receiving.clone(), made_tx.clone());
            let (connected_tx, connected_rx) = mpsc::channel::<()>();
            connected.push(connected_tx);
            std::thread::spawn(move || {
                let node = Endpoint::new(&format!("actor-{actor}"), topology, stop).unwrap();
                let width = RealBatch::width_of(3, 1);
                let publisher = node.publisher::<f32>(Channel::Real, width, actor).unwrap();
                made_tx.send(()).unwrap();
                connected_rx.recv().unwrap();
                publisher.connect().unwrap();
                let mut lead = 0;
                for t in 0..ITERATIONS {
                    if actor == 0 {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    let rows = row(actor, t);
                    publisher
                        .send(Stamp { version: 0, iteration: t, rows: 1 }, rows.as_slice())
                        .unwrap();
                    lead = lead.max(t - receiving.load(Ordering::SeqCst).min(t));
                }
                // A publisher's unread frames go with it: stay until the consumer is done.
                connected_rx.recv().unwrap();
                lead
            })
        })
        .collect();
    made_rx.recv().unwrap();
    made_rx.recv().unwrap();
    intake.connect().unwrap();
    connected.iter().for_each(|c| c.send(()).unwrap());
    for t in 0..ITERATIONS {
        receiving.store(t, Ordering::SeqCst);
        let merged = intake.receive(t).unwrap();
        assert_eq!(merged.len(), 2);
        for actor in 0..2 {
            assert_eq!(merged.get(actor).0.obs, &[actor as f32, t as f32, 0.0], "iteration {t}");
        }
    }
    connected.iter().for_each(|c| c.send(()).unwrap());
    let leads: Vec<u64> = actors.into_iter().map(|a| a.join().unwrap()).collect();
    // The slow actor paces the consumer; the fast one fills its buffer and then waits.
    assert!(leads[1] <= buffer, "actor 1 ran {} iterations ahead, buffer {buffer}", leads[1]);
    assert!(leads[1] >= buffer / 2, "actor 1 never ran ahead (lead {}): not tested", leads[1]);
}
