//! The Calibrate pane's work: steps started (on the rig worker with the
//! rig lent, or on a thread of their own) and cancelled by the e-stop,
//! their results saved into the profile through `ProfileEdit::save` (a
//! backup, the `# [measured]` comments, the rig's own profile made from a
//! shipped one) with one undo, each run's record kept beside the profile,
//! and the calibration report written into the session's folder. Also the
//! profile watch: a profile file changed on disk by another program is
//! offered for reloading (`Ctrl-r`).

use super::App;
use crate::checklist::{self, Outcome, Step, StepRecord};
use crate::profile::{self, LoadedProfile, ProfileEdit};
use crate::tui::effect::Level;
use crate::tui::feeds::steps::{CalibCancel, CalibError, Place, StepUpdate};
use crate::tui::panes::calibrate::{Pending, Undo};
use std::path::{Path, PathBuf};

/// How often the profile file is looked at for a change.
pub const PROFILE_WATCH_S: f64 = 1.0;

fn now_unix_s() -> f64 {
    time::OffsetDateTime::now_utc().unix_timestamp_nanos() as f64 * 1e-9
}

/// The profile at `path` as it is on disk (none: the built-in copy).
fn load_from(path: Option<&Path>) -> Result<LoadedProfile, String> {
    match path {
        Some(p) => profile::load(&p.display().to_string(), &[]).map_err(|e| e.to_string()),
        None => profile::parse(profile::EMBEDDED_DEFAULT, "<embedded>").map_err(|e| e.to_string()),
    }
}

/// The file the console's profile is read from now: its own, or for a
/// shipped profile the rig's own profile once a save has made it (a
/// profile name resolves to that from then on).
pub fn watched_path(path: Option<&Path>) -> Option<PathBuf> {
    let p = path?;
    if profile::is_shipped(p) {
        let stem = p.file_stem()?.to_str()?;
        let own = profile::rig_profiles_dir()?.join(format!("{stem}.toml"));
        if own.exists() {
            return Some(own);
        }
    }
    Some(p.to_path_buf())
}

impl App {
    /// Where the steps run on this console (the pane shows it).
    pub(super) fn refresh_places(&mut self) {
        let places = match &self.steps {
            Some(r) => Step::ALL.iter().map(|s| (*s, r.place(*s))).collect(),
            None => Vec::new(),
        };
        self.state.calibrate.places = places;
    }

    /// Read the checklist again against the profile file and its records.
    pub fn refresh_checklist(&mut self) {
        let c = &mut self.state.calibrate;
        let path = self.state.profile_path.clone();
        let loaded = match load_from(path.as_deref()) {
            Ok(l) => l,
            Err(e) => {
                c.error = Some(format!("the profile does not load: {e}"));
                return;
            }
        };
        let records = checklist::records_path(path.as_deref())
            .map_err(|e| e.to_string())
            .and_then(|p| {
                checklist::Records::load(&p)
                    .map(|r| (p, r))
                    .map_err(|e| e.to_string())
            });
        match records {
            Ok((p, r)) => {
                c.rows = checklist::status(&loaded, &r, now_unix_s());
                if let Some(v) = &c.view {
                    checklist::apply_background_view(&mut c.rows, v);
                }
                c.records = Some(p);
                c.error = None;
            }
            Err(e) => c.error = Some(format!("the calibration records: {e}")),
        }
    }

    /// Compare the saved background with the camera's view (when this
    /// console has a camera): on a thread, its answer marks the background
    /// stale when the view has changed.
    pub fn check_view(&mut self) {
        let Some(runner) = self.steps.clone() else {
            return;
        };
        if self.state.calibrate.view_running || !runner.has_view() {
            return;
        }
        if runner.spawn_view(self.jobs.clone()) {
            self.state.calibrate.view_running = true;
        }
    }

    /// Another pane's key for a checklist step (Vision's `L` and `C`): the
    /// Calibrate pane opens with `step` selected and starts it as its own
    /// `Enter` does (asked first when it drives the rig; refused while a
    /// step runs or a result waits, or where it cannot run here), so it runs
    /// on this console's rig and its result is accepted or rejected there.
    pub(super) fn open_step(&mut self, step: Step) {
        self.apply(crate::tui::action::Action::FocusPane(
            crate::tui::action::PaneId::Calibrate,
        ));
        let effects = self.state.calibrate.run(step);
        self.run(effects);
    }

    /// Run `step` (the pane allowed it and, for the rig, asked).
    pub(super) fn start_step(&mut self, step: Step) {
        let Some(runner) = self.steps.clone() else {
            return self
                .state
                .say(Level::Warn, crate::tui::panes::calibrate::NO_RUNNER);
        };
        if self.state.calibrate.running.is_some() {
            return self.state.say(Level::Warn, "a step is running");
        }
        let cancel = CalibCancel::default();
        let p = self.state.profile.clone();
        let started = match runner.place(step) {
            Place::Rig => {
                let job = runner.rig_job(step, p, self.jobs.clone(), cancel.clone());
                self.request(crate::tui::feeds::rig::Request::Job(job));
                Ok(())
            }
            Place::Host => runner
                .spawn_host(step, p, self.jobs.clone(), cancel.clone())
                .map_err(|e| e.to_string()),
            Place::Unavailable(why) => Err(why),
        };
        match started {
            Ok(()) => {
                self.step_cancel = Some(cancel);
                self.state.calibrate.started(step);
                self.state.say(
                    Level::Info,
                    format!("{}: running ({})", step.name(), step.title()),
                );
            }
            Err(why) => self
                .state
                .say(Level::Error, format!("{} cannot start: {why}", step.name())),
        }
    }

    /// The e-stop or `Esc`: the running step stops and reports cancelled.
    pub(super) fn cancel_step(&mut self) {
        if let Some(c) = self.step_cancel.take() {
            c.cancel();
            if let Some(r) = &self.state.calibrate.running {
                let name = r.step.name();
                self.state.say(Level::Warn, format!("cancelling {name}"));
            }
        }
    }

    /// A step job's report.
    pub(super) fn on_step(&mut self, u: StepUpdate) {
        match u {
            StepUpdate::Progress {
                step,
                fraction,
                elapsed_s,
            } => self.state.calibrate.progress(step, fraction, elapsed_s),
            StepUpdate::Finished(step, result) => {
                self.step_cancel = None;
                let c = &mut self.state.calibrate;
                c.running = None;
                match result {
                    Ok(r) => {
                        let doc: toml::Table = load_from(self.state.profile_path.as_deref())
                            .ok()
                            .and_then(|l| l.text.parse().ok())
                            .unwrap_or_default();
                        let saved = r
                            .values
                            .iter()
                            .map(|(k, _)| {
                                let now = checklist::key_text(&doc, k).parse::<f64>().ok();
                                (k.clone(), now)
                            })
                            .collect();
                        let text =
                            format!("{} done: {} (s accepts, x rejects)", step.name(), r.summary);
                        c.note = None;
                        c.pending = Some(Pending {
                            step,
                            result: r,
                            saved,
                        });
                        self.state.say(Level::Ok, text);
                    }
                    Err(CalibError::Cancelled) => {
                        let text =
                            format!("{}: cancelled (nothing saved or recorded)", step.name());
                        c.note = Some((Level::Warn, text.clone()));
                        self.state.say(Level::Warn, text);
                    }
                    Err(e) => {
                        let why = e.to_string().replace(['\n', '\r'], " ");
                        let text = format!("{} failed: {why}", step.name());
                        c.note = Some((Level::Error, text.clone()));
                        self.state.say(Level::Error, text);
                        self.record_failure(step, &why);
                    }
                }
            }
            StepUpdate::View(v) => {
                let c = &mut self.state.calibrate;
                c.view_running = false;
                if let Some(why) = v.as_ref().and_then(|v| v.stale_reason()) {
                    self.state
                        .say(Level::Warn, format!("{}: {why}", Step::Background.name()));
                }
                self.state.calibrate.view = v;
                self.refresh_checklist();
            }
            StepUpdate::Report(r) => {
                let c = &mut self.state.calibrate;
                c.report_running = false;
                match r {
                    Ok(path) => {
                        c.report = Some(path.clone());
                        self.state
                            .say(Level::Ok, format!("calibration report written: {path}"));
                    }
                    Err(e) => self
                        .state
                        .say(Level::Error, format!("no calibration report: {e}")),
                }
            }
        }
    }

    fn rig_name(&self) -> String {
        self.steps.as_ref().map_or_else(
            || self.state.status.rig_name.clone(),
            |r| r.rig_name.clone(),
        )
    }

    fn record_failure(&mut self, step: Step, why: &str) {
        let path = self.state.profile_path.clone();
        let rig = self.rig_name();
        if let Ok(l) = load_from(path.as_deref()) {
            let rec = StepRecord::now(step, &rig, &l, Outcome::Failed(why.to_string()));
            if let Err(e) = checklist::record(path.as_deref(), rec) {
                self.state.say(
                    Level::Error,
                    format!("{} failed, and not recorded: {e}", step.name()),
                );
            }
        }
        self.refresh_checklist();
    }

    /// `s`: the result's keys into the profile (a backup of the old file),
    /// and the step's record beside it.
    pub(super) fn accept_step(&mut self) {
        let Some(p) = self.state.calibrate.pending.clone() else {
            return;
        };
        let rig = self.rig_name();
        let writes = p.writes();
        let path = self.state.profile_path.clone();
        let mut previous = std::collections::BTreeMap::new();
        let mut undo = None;
        // A new camera distance carries the launch point measured at the old.
        let carry = load_from(path.as_deref()).ok().and_then(|l| {
            let records = checklist::records_path(path.as_deref())
                .ok()
                .and_then(|r| checklist::Records::load(&r).ok())
                .unwrap_or_default();
            checklist::Carry::for_save(
                p.step,
                &l,
                &records,
                writes.iter().map(|(k, v)| (k.as_str(), *v)),
            )
        });
        let (saved_path, said) = if writes.is_empty() {
            (path.clone(), format!("{}: recorded as done", p.step.name()))
        } else {
            let edit = ProfileEdit::new()
                .add_missing()
                .set_all(writes.iter().map(|(k, v)| (k.clone(), *v)))
                .set_all(carry.as_ref().map(|c| {
                    let (k, v) = c.value();
                    (k.to_string(), v)
                }))
                .noting(format!(
                    "calibrate {} in the console on {rig}, {}",
                    p.step.name(),
                    crate::export::runlog::local_date()
                ));
            match edit.save(path.as_deref()) {
                Ok(edited) => {
                    for c in &edited.changes {
                        if let Some(o) = c.old {
                            previous.insert(c.key.clone(), o);
                        }
                    }
                    undo = Some(Undo {
                        step: p.step,
                        path: edited.path.clone(),
                        previous: previous.iter().map(|(k, v)| (k.clone(), *v)).collect(),
                    });
                    (Some(edited.path.clone()), edited.describe())
                }
                Err(e) => {
                    return self
                        .state
                        .say(Level::Error, format!("{}: not saved: {e}", p.step.name()));
                }
            }
        };
        let loaded = match load_from(saved_path.as_deref()) {
            Ok(l) => l,
            Err(e) => {
                return self.state.say(
                    Level::Error,
                    format!("saved, but the profile does not load: {e}"),
                )
            }
        };
        let mut said = said;
        if let Some(c) = &carry {
            said = format!("{said}; {}", c.describe());
            if let Err(e) =
                checklist::record(saved_path.as_deref(), c.record(&rig, &loaded, p.step))
            {
                self.state.say(
                    Level::Error,
                    format!("the launch point's carry was not recorded: {e}"),
                );
            }
        }
        let mut rec = StepRecord::now(p.step, &rig, &loaded, Outcome::Ok)
            .with_values(p.result.values.iter().map(|(k, v)| (k.as_str(), *v)));
        for (k, ci) in &p.result.ci95 {
            rec = rec.with_ci95(k, *ci);
        }
        for l in &p.result.run_logs {
            rec = rec.with_run_log(l);
        }
        for f in &p.result.files {
            rec = rec.with_file(f);
        }
        rec.previous = previous;
        let recorded = checklist::record(saved_path.as_deref(), rec);
        if p.step == Step::Background {
            // A new background: compared afresh with the view.
            self.state.calibrate.view = None;
            self.check_view();
        }
        self.use_profile(loaded);
        let c = &mut self.state.calibrate;
        c.pending = None;
        if undo.is_some() {
            c.undo = undo;
        }
        c.note = Some((Level::Ok, said.clone()));
        match recorded {
            Ok(_) => self.state.say(Level::Ok, said),
            Err(e) => self.state.say(
                Level::Error,
                format!("{said}; the record was not kept: {e}"),
            ),
        }
        self.refresh_checklist();
    }

    /// `u`: the values the last accept replaced, written back.
    pub(super) fn undo_step(&mut self) {
        let Some(u) = self.state.calibrate.undo.take() else {
            return;
        };
        let edit = ProfileEdit::new()
            .set_all(u.previous.iter().map(|(k, v)| (k.clone(), *v)))
            .noting(format!(
                "undo of calibrate {} in the console, {}",
                u.step.name(),
                crate::export::runlog::local_date()
            ));
        match edit.save(Some(&u.path)) {
            Ok(edited) => {
                let said = format!("undone: {}", edited.describe());
                if let Ok(l) = load_from(Some(&edited.path)) {
                    self.use_profile(l);
                }
                self.state.calibrate.note = Some((Level::Ok, said.clone()));
                self.state.say(Level::Ok, said);
                self.refresh_checklist();
            }
            Err(e) => {
                self.state.say(Level::Error, format!("not undone: {e}"));
                self.state.calibrate.undo = Some(u);
            }
        }
    }

    /// `r`: the calibration report into the session's folder.
    pub(super) fn write_report(&mut self) {
        let Some(runner) = self.steps.clone() else {
            return self
                .state
                .say(Level::Warn, crate::tui::panes::calibrate::NO_RUNNER);
        };
        let stamp = time::OffsetDateTime::now_utc()
            .format(time::macros::format_description!(
                "[year][month][day]-[hour][minute][second]"
            ))
            .unwrap_or_else(|_| "now".into());
        let dir = self.export_dir.join(format!("calibration-report-{stamp}"));
        match runner.spawn_report(dir.clone(), self.jobs.clone()) {
            Ok(()) => {
                self.state.calibrate.report_running = true;
                self.state.say(
                    Level::Info,
                    format!("writing the calibration report into {} …", dir.display()),
                );
            }
            Err(e) => self
                .state
                .say(Level::Error, format!("cannot write the report: {e}")),
        }
    }

    /// Use `loaded` as the console's profile from now on (a save made the
    /// rig's own profile, or a reload): the panes that read the profile
    /// see it; what the rig runs changes only when applied (Gains).
    fn use_profile(&mut self, loaded: LoadedProfile) {
        let s = &mut self.state;
        s.profile = loaded.profile.clone();
        s.profile_path = loaded.path.clone();
        s.status.profile_label = format!("{} ({})", s.profile.meta.name, loaded.source);
        s.gains.redesign(&s.profile, &self.designer);
        s.profile_changed = None;
        self.watched = watched_path(s.profile_path.as_deref())
            .and_then(|p| std::fs::read_to_string(&p).ok().map(|t| (p, t)));
        self.note_rig_file();
    }

    /// A reload: the panes' fields taken from the profile (the friction
    /// sweep's voltages, the strike's target and zone) read it again,
    /// unless their sweep or strike is running.
    fn refresh_fields_from_profile(&mut self) {
        let s = &mut self.state;
        if !s.friction.running() {
            let (lo, hi, steps) = crate::tui::panes::friction::FrictionState::default_range(
                &s.profile,
                s.friction.axis,
            );
            (s.friction.v_min_v, s.friction.v_max_v, s.friction.steps) = (lo, hi, steps);
        }
        if !s.strike.strikes.running() {
            s.strike.target_distance_m = s.profile.strike.target_distance_m;
            s.strike.zone_height_m = s.profile.strike.zone_height_m;
        }
    }

    /// The profile file as the console knows it now (after its own saves).
    pub fn rebaseline_profile(&mut self) {
        self.watched = watched_path(self.state.profile_path.as_deref())
            .and_then(|p| std::fs::read_to_string(&p).ok().map(|t| (p, t)));
        self.note_rig_file();
    }

    /// The profile file as it is now: when its values differ from the
    /// last seen (a save, a calibration redone, a reload), the strikes
    /// learnt before are forgotten.
    fn note_rig_file(&mut self) {
        let Some((path, _)) = &self.watched else {
            return;
        };
        let Ok(loaded) = load_from(Some(path)) else {
            return;
        };
        let digest = crate::strike::run::rig_digest(&loaded.profile);
        if let Some(old) = self.rig_file_digest.replace(digest) {
            if old != digest {
                let (said, effects) = self.state.strike.strikes.rig_changed(&loaded.profile);
                if let Some(text) = said {
                    // Beside what the save or reload said.
                    let s = &mut self.state;
                    let (level, text) = match s.message.take() {
                        Some(m) => (m.level, format!("{}; {text}", m.text)),
                        None => (Level::Info, text),
                    };
                    s.say(level, text);
                }
                self.run(effects);
            }
        }
    }

    /// Look at the profile file (at most every `PROFILE_WATCH_S`): changed
    /// on disk since the console read or saved it, it is offered for
    /// reloading (a status-bar banner and `Ctrl-r`). True when it changed.
    pub fn watch_profile(&mut self, now: std::time::Instant) -> bool {
        let due = self
            .last_watch
            .is_none_or(|t| now.duration_since(t).as_secs_f64() >= PROFILE_WATCH_S);
        if !due || self.state.replay.is_some() {
            return false;
        }
        self.last_watch = Some(now);
        let Some(path) = watched_path(self.state.profile_path.as_deref()) else {
            return false;
        };
        let Ok(text) = std::fs::read_to_string(&path) else {
            return false;
        };
        let changed = match &self.watched {
            None => {
                self.watched = Some((path, text));
                return false;
            }
            Some((p, t)) => *p != path || *t != text,
        };
        if changed && self.state.profile_changed.as_ref() != Some(&path) {
            self.state.say(
                Level::Warn,
                format!(
                    "{} changed on disk: Ctrl-r reloads it (the console still uses what it read)",
                    path.display()
                ),
            );
            self.state.profile_changed = Some(path);
            self.dirty = true;
            return true;
        }
        false
    }

    /// `Ctrl-r`: the profile as it is on disk now.
    pub(super) fn reload_profile(&mut self) {
        let Some(path) = self.state.profile_changed.clone() else {
            return self
                .state
                .say(Level::Info, "the profile has not changed on disk");
        };
        match load_from(Some(&path)) {
            Ok(l) => {
                let source = l.source.clone();
                self.use_profile(l);
                self.refresh_fields_from_profile();
                self.refresh_checklist();
                self.state.say(
                    Level::Ok,
                    format!("reloaded {source} (the rig keeps the controllers it runs until Gains applies new ones)"),
                );
            }
            Err(e) => self.state.say(
                Level::Error,
                format!(
                    "{} does not load: {e} (the console keeps what it has)",
                    path.display()
                ),
            ),
        }
    }
}
