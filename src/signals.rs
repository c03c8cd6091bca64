//! SIGINT, SIGTERM and SIGHUP: by default they delete this process's temporary outputs and
//! exit with status 130, so an interrupted command leaves no partial file or folder; a
//! command that stops gracefully on Ctrl-C (`record`, `live`) asks for [`stop_flag`] instead.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

static STOP: OnceLock<Arc<AtomicBool>> = OnceLock::new();
static GRACEFUL: AtomicBool = AtomicBool::new(false);

/// Installs the handler; called once by `main`.
pub fn install() -> anyhow::Result<()> {
    let stop = Arc::clone(STOP.get_or_init(Default::default));
    ctrlc::set_handler(move || {
        if GRACEFUL.load(Ordering::SeqCst) {
            stop.store(true, Ordering::SeqCst);
        } else {
            eprintln!("interrupted: no output written");
            // The list of temporaries stays locked until the process is gone: the main
            // thread, still running, cannot make one after the removal.
            evade_rigs::recording::remove_temporaries_and_exit(130);
        }
    })
    .map_err(|e| anyhow::anyhow!("cannot install the signal handler: {e}"))
}

/// From now on a signal sets the returned flag (the command stops and finishes its outputs)
/// instead of ending the process.
pub fn stop_flag() -> Arc<AtomicBool> {
    GRACEFUL.store(true, Ordering::SeqCst);
    Arc::clone(STOP.get_or_init(Default::default))
}
