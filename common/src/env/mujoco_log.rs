//! MuJoCo's messages go through `tracing`, not to the console and a `MUJOCO_LOG.TXT` in the
//! working directory.

use std::sync::Once;

use mujoco_rs::wrappers::mj_logging::{MjLogMessage, MjtLogLevel};

static INSTALL: Once = Once::new();

/// Installs the handler once; every model load calls this first, so no MuJoCo call can run
/// concurrently with the installation (a second caller blocks on the `Once`).
pub(crate) fn route_to_tracing() {
    INSTALL.call_once(|| {
        // SAFETY: runs before this process loads its first model (see above), and the handler
        // is thread-safe (it only emits tracing events).
        unsafe { mujoco_rs::logging::set_log_handler(handle) };
    });
}

fn handle(message: &MjLogMessage) {
    let subject = message.subject();
    let body = message.body().unwrap_or("");
    match message.level() {
        MjtLogLevel::mjLOG_ERROR => tracing::error!(target: "mujoco", "{subject} {body}"),
        // Gymnasium's half_cheetah.xml uses this attribute; the warning is known and harmless.
        MjtLogLevel::mjLOG_WARNING if subject.contains("'settotalmass' is deprecated") => {
            tracing::debug!(target: "mujoco", "{subject} {body}")
        }
        MjtLogLevel::mjLOG_WARNING => tracing::warn!(target: "mujoco", "{subject} {body}"),
        MjtLogLevel::mjLOG_INFO => tracing::debug!(target: "mujoco", "{subject} {body}"),
        _ => tracing::trace!(target: "mujoco", "{subject} {body}"),
    }
}
