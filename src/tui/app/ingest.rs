//! `App::ingest`: what the rig worker, the vision feed and the job threads
//! report, to the status bar or to the pane it is for.

use super::App;
use crate::rig::RigRefusal;
use crate::rig::Trip;
use crate::tui::action::PaneId;
use crate::tui::effect::Level;
use crate::tui::feeds::replay::READ_ONLY;
use crate::tui::feeds::rig::Update;

fn trip_text(t: &Trip) -> String {
    let axis = t
        .axis
        .map(|a| format!(" on {}", a.name()))
        .unwrap_or_default();
    format!("{}{axis} at t={:.3} s", t.reason.describe(), t.t_s)
}

/// How to recover from a trip, in words.
fn recovery(t: &Trip) -> &'static str {
    use crate::rig::TripReason as R;
    match t.reason {
        R::EStop => "R clears the latch, then A arms",
        R::PositionLimit => {
            "R clears, A arms, then h on Encoders holds the axis within its limits (a freely turning axis is taken as its nearest equivalent angle)"
        }
        R::VelocityLimit => "R clears, A arms; the axis was driven too fast: a smaller step or gain",
        R::FollowingError => {
            "R clears, A arms; the axis could not follow its reference: check the gains (Gains) or the load"
        }
        R::Watchdog => {
            "R clears, A arms; the host went silent (a stall or a lost link): the status bar shows the link"
        }
    }
}

impl App {
    /// Apply one report from the rig worker or a job.
    pub fn ingest(&mut self, u: Update) {
        let s = &mut self.state;
        match u {
            Update::Samples(batch) => {
                // Redraw only for what shows: the charts, the armed state,
                // the latch, and the status bar's rig clock (whole seconds).
                let mut visible = false;
                if let Some(last) = batch.last() {
                    s.strike.strikes.tilt_rad = Some(last.position_rad[1]);
                    visible |= s.status.on_sample(last);
                    if !last.tripped && s.status.latched.is_some() {
                        s.status.latched = None;
                        s.say(Level::Ok, "latch cleared");
                        visible = true;
                    }
                }
                visible |= s.encoders.push_samples(&batch) && s.pane == PaneId::Encoders;
                visible |= self.refresh_replay();
                self.dirty |= visible;
                return;
            }
            Update::ReplayHistory(history) => {
                s.encoders.replace_history(&history);
                if let Some(last) = history.last() {
                    s.status.on_sample(last);
                }
                if let Some(c) = &self.replay {
                    // Launches after the new position have not happened yet.
                    s.strike.forget_after(c.session_t_s());
                }
                self.refresh_replay();
            }
            Update::Trip(t) if s.replay.is_some() => {
                // Recorded: shown, not latched (there is nothing to re-arm).
                s.say(Level::Error, format!("recorded TRIP: {}", trip_text(&t)));
            }
            Update::Refused(RigRefusal::ReadOnlyReplay) if s.replay.is_some() => {
                s.say(Level::Warn, READ_ONLY);
            }
            Update::Refused(r) if s.replay.is_some() => {
                s.say(Level::Error, format!("recorded refusal: {r}"));
            }
            Update::Trip(t) => {
                s.status.latched = Some(t);
                s.status.armed = false;
                s.say(
                    Level::Error,
                    format!("TRIP: {}: {}", trip_text(&t), recovery(&t)),
                );
            }
            Update::Ball(b) => {
                let recorded = self.replay.is_some();
                let effects = s.strike.on_ball(b, recorded, &s.profile);
                self.run(effects);
            }
            Update::Refused(r) => {
                s.encoders.on_refused(&r);
                s.say(Level::Error, format!("refused: {r}"));
            }
            // A link event is news about the link, not a refused command.
            Update::Link(e) => s.say(
                if e.is_failure() {
                    Level::Error
                } else {
                    Level::Warn
                },
                e.describe(),
            ),
            Update::SendFailed(r) => s.say(Level::Error, format!("not sent: {r}")),
            Update::Health(h) => {
                let changed = s.status.health != h;
                s.status.health = h;
                if h.tripped.is_some() && s.status.latched.is_none() {
                    s.status.latched = h.tripped;
                }
                if !changed {
                    return;
                }
            }
            Update::Sweep(st) => {
                let effects = s.friction.on_sweep(st);
                self.run(effects);
            }
            Update::SweepPoints(p) => s.friction.points.extend(p),
            Update::Vision(v) => {
                let shown = matches!(s.pane, PaneId::Vision | PaneId::Strike);
                let seen = match &v {
                    crate::tui::feeds::vision::VisionUpdate::Detection(p) => {
                        s.strike.on_detection(*p)
                    }
                    _ => Vec::new(),
                };
                let fit = s.vision.ingest(v);
                if let Some(fit) = fit {
                    s.strike.on_fit(fit, &s.profile);
                }
                if !seen.is_empty() {
                    self.run(seen);
                }
                if !shown {
                    return;
                }
            }
            Update::Exported(r) => {
                s.exports_pending = s.exports_pending.saturating_sub(1);
                match r {
                    Ok(p) => s.say(Level::Ok, format!("exported {}", p.display())),
                    Err(e) => s.say(Level::Error, format!("export failed: {e}")),
                }
            }
            Update::Strike(u) => {
                let effects = s.strike.on_strike(*u);
                self.run(effects);
            }
            Update::Step(u) => self.on_step(u),
            Update::StrikeRefused(why) => s.say(Level::Error, format!("no strike: {why}")),
            Update::RigGone(why) => {
                if s.status.rig_gone.is_none() {
                    s.say(Level::Error, format!("rig lost: {why}"));
                }
                s.status.rig_gone = Some(why);
                s.status.armed = false;
            }
        }
        self.dirty = true;
    }
}
