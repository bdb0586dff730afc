//! Speed of the pipeline's transport (criterion): one snapshot published and received on real
//! iceoryx2 shared memory, with the copy a consumer makes of it, for the policy of the fast
//! preset on HalfCheetah (73 484 floats, 2×256) and a 1 M-float payload (an ensemble's size);
//! once in one thread (publish, then receive: the transport's cost without a wake-up) and once
//! as a round trip to a second thread that answers each frame with a one-float ack (cost
//! including both wake-ups), beside the round trip of the ack alone.
//!
//! `cargo bench -p rewsac-common --bench ipc`

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rewsac_common::ipc::{Channel, Endpoint, Stamp, Topology};
use rewsac_common::pipeline::cleanup::RemovedOnDrop;

const SIZES: [(&str, usize); 2] = [("policy 73k", 73_484), ("ensemble 1M", 1 << 20)];

/// A topology of its own, and the guard that removes its files when the benchmark ends.
fn topology(name: &str) -> (Topology, RemovedOnDrop) {
    let prefix = format!("rwbench_{name}_{}_", std::process::id());
    let topology = Topology {
        run_id: format!("bench-{name}-{}", std::process::id()),
        actors: 1,
        max_staleness: 0,
        deadline: Duration::from_secs(10),
        shm_prefix: Some(prefix.clone()),
    };
    (topology, RemovedOnDrop(prefix))
}

fn endpoint(role: &str, topology: &Topology) -> Endpoint {
    Endpoint::new(role, topology.clone(), Arc::new(AtomicBool::new(false)))
        .unwrap_or_else(|e| panic!("{e}"))
}

fn one_thread(c: &mut Criterion) {
    let mut g = c.benchmark_group("ipc one thread: publish, receive, copy out");
    for (name, len) in SIZES {
        let (topo, _leaves) = topology("one");
        let node = endpoint("bench", &topo);
        let sub = node.subscriber::<f32>(Channel::Policy).unwrap_or_else(|e| panic!("{e}"));
        let publisher =
            node.publisher::<f32>(Channel::Policy, len, 0).unwrap_or_else(|e| panic!("{e}"));
        let (payload, mut copy) = (vec![0.5f32; len], vec![0.0f32; len]);
        g.throughput(Throughput::Bytes(4 * len as u64));
        g.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| {
                publisher
                    .send(Stamp { rows: 1, ..Stamp::default() }, &payload)
                    .unwrap_or_else(|e| panic!("{e}"));
                let frame = sub.recv().unwrap_or_else(|e| panic!("{e}"));
                copy.copy_from_slice(frame.payload());
            })
        });
    }
    g.finish();
}

fn round_trip(c: &mut Criterion) {
    let mut g = c.benchmark_group("ipc round trip to a second thread");
    for (name, len) in [("ack alone", 1)].into_iter().chain(SIZES) {
        let (topo, _leaves) = topology("rt");
        let node = endpoint("bench", &topo);
        let acks = node.subscriber::<f32>(Channel::Critic).unwrap_or_else(|e| panic!("{e}"));
        let publisher =
            node.publisher::<f32>(Channel::Policy, len, 0).unwrap_or_else(|e| panic!("{e}"));
        let stop = Arc::new(AtomicBool::new(false));
        let echo = std::thread::spawn({
            let (topo, stop) = (topo.clone(), stop.clone());
            move || {
                let node = endpoint("echo", &topo);
                let sub = node.subscriber::<f32>(Channel::Policy).unwrap_or_else(|e| panic!("{e}"));
                let ack =
                    node.publisher::<f32>(Channel::Critic, 1, 0).unwrap_or_else(|e| panic!("{e}"));
                let mut copy = vec![0.0f32; len];
                ack.send(Stamp::default(), &[0.0]).unwrap_or_else(|e| panic!("{e}"));
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    let Ok(frame) = sub.recv_within(Duration::from_millis(200)) else { continue };
                    copy.copy_from_slice(frame.payload());
                    ack.send(Stamp::default(), &[0.0]).unwrap_or_else(|e| panic!("{e}"));
                }
            }
        });
        // The echo is ready once its first ack arrives.
        acks.recv().unwrap_or_else(|e| panic!("{e}"));
        let payload = vec![0.5f32; len];
        g.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| {
                publisher
                    .send(Stamp { rows: 1, ..Stamp::default() }, &payload)
                    .unwrap_or_else(|e| panic!("{e}"));
                acks.recv().unwrap_or_else(|e| panic!("{e}"));
            })
        });
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let _ = echo.join();
    }
    g.finish();
}

criterion_group!(benches, one_thread, round_trip);
criterion_main!(benches);
