//! Driving a sweep on a rig from start to end.

use super::{Sweep, SweepError, SweepStatus};
use crate::rig::Rig;
use crate::rig::Telemetry;

/// Drive a sweep on a rig to its end: grant rig time in small steps (at
/// wall-clock pace on a real-time rig), feed the telemetry, send the commands.
/// `keep_going` is polled every step; returning false cancels the sweep with
/// zero voltage. `observe` sees every sample batch (for logs and progress).
pub fn run_sweep(
    rig: &mut dyn Rig,
    sweep: &mut Sweep,
    mut keep_going: impl FnMut(&Sweep) -> bool,
    mut observe: impl FnMut(&Sweep, &Telemetry),
) -> Result<(), SweepError> {
    let now = rig.now_s();
    for c in sweep.start(now) {
        rig.send(c)?;
    }
    let step_s = 0.01;
    // A generous bound on rig time so a stuck state machine cannot hang the host.
    let max_s = 600.0;
    let t0 = rig.now_s();
    loop {
        let tel = rig.run_for(step_s)?;
        for t in &tel {
            observe(sweep, t);
            for c in sweep.on_telemetry(t) {
                rig.send(c)?;
            }
        }
        match sweep.status() {
            SweepStatus::Done => break,
            SweepStatus::Aborted(why) => {
                // Let the zero-voltage commands take effect before returning.
                let _ = rig.run_for(step_s)?;
                return Err(SweepError::Aborted(why.clone()));
            }
            SweepStatus::Running => {}
        }
        if !keep_going(sweep) {
            for c in sweep.cancel("cancelled") {
                rig.send(c)?;
            }
            let _ = rig.run_for(step_s)?;
            return Err(SweepError::Aborted("cancelled".into()));
        }
        if rig.now_s() - t0 > max_s {
            for c in sweep.cancel("timed out") {
                rig.send(c)?;
            }
            let _ = rig.run_for(step_s)?;
            return Err(SweepError::Aborted(format!(
                "no end after {max_s} s of rig time"
            )));
        }
    }
    // Let the closing commands take effect.
    let _ = rig.run_for(step_s)?;
    Ok(())
}
