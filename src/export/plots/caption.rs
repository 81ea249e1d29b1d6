//! The caption under a plot (profile, gains, date, run) and the number
//! formatting shared by captions and axis ticks.

use super::*;

/// The caption line under a plot.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Caption {
    pub profile_name: String,
    /// Drawn compactly as `key=value` pairs.
    pub gains: Value,
    /// Human-readable date, e.g. "2025-03-01 14:02:11 UTC".
    pub date: String,
    pub run_id: String,
    /// Replaces the kind's title when set.
    pub title: Option<String>,
    /// Lines drawn under the caption line (e.g. a window's statistics).
    pub lines: Vec<String>,
    /// The rig the run ran on ("sim", "serial:/dev/ttyUSB0"...).
    pub rig: String,
    /// Where the profile came from (its file, or "embedded").
    pub profile_source: String,
    /// The controllers that ran ("pan model, tilt model").
    pub controllers: String,
}

impl Caption {
    /// The caption of a run: every plot's, from the CLI or the console.
    /// `start_rfc3339` is when the run started (a manifest's `start`),
    /// `gains` as [`caption_gains`] writes them.
    pub fn for_run(profile_name: &str, gains: Value, start_rfc3339: &str, run_id: &str) -> Self {
        Caption {
            profile_name: profile_name.into(),
            gains,
            date: human_date(start_rfc3339),
            run_id: run_id.into(),
            title: None,
            lines: Vec::new(),
            rig: String::new(),
            profile_source: String::new(),
            controllers: String::new(),
        }
    }

    /// The caption of a recorded run.
    pub fn from_manifest(m: &Manifest) -> Self {
        let mut c = Self::for_run(&m.profile.name, m.gains.clone(), &m.start, &m.id);
        c.profile_source = m.profile.source.clone();
        // The command line's --rig (the simulated rig when none is given).
        let args = &m.command_line;
        c.rig = args
            .iter()
            .position(|a| a == "--rig")
            .and_then(|i| args.get(i + 1).cloned())
            .or_else(|| {
                args.iter()
                    .find_map(|a| a.strip_prefix("--rig=").map(str::to_string))
            })
            .unwrap_or_else(|| "sim".into());
        // A run that names its controller (step, track) says it.
        let axis = m.extra.get("axis").and_then(|v| v.as_str());
        let kind = m.extra.get("controller").and_then(|v| v.as_str());
        if let (Some(a), Some(k)) = (axis, kind) {
            c.controllers = format!("{a} {k}");
        }
        c
    }

    /// The caption as one line: profile, date, run, then the gains (last,
    /// as the part cut short when the line is too long for the plot).
    pub fn text(&self) -> String {
        let mut parts = Vec::new();
        if !self.profile_name.is_empty() {
            if self.profile_source.is_empty() {
                parts.push(format!("profile {}", self.profile_name));
            } else {
                parts.push(format!(
                    "profile {} ({})",
                    self.profile_name, self.profile_source
                ));
            }
        }
        if !self.rig.is_empty() {
            parts.push(format!("rig {}", self.rig));
        }
        if !self.controllers.is_empty() {
            parts.push(self.controllers.clone());
        }
        if !self.date.is_empty() {
            parts.push(self.date.clone());
        }
        if !self.run_id.is_empty() {
            parts.push(format!("run {}", self.run_id));
        }
        let gains = compact_gains(&self.gains);
        if !gains.is_empty() {
            parts.push(format!("gains {gains}"));
        }
        parts.join("  ·  ")
    }
}

/// The gains a run's caption (and its manifest) names: the PID gains of both
/// axes and the pan's LQR weights.
pub fn caption_gains(g: &crate::rig::GainSet) -> Value {
    let [pan, tilt] = &g.pid;
    serde_json::json!({
        "pan_kp": pan.kp_nm_per_rad, "pan_ki": pan.ki_nm_per_rad_s, "pan_kd": pan.kd_nm_s_per_rad,
        "tilt_kp": tilt.kp_nm_per_rad, "tilt_ki": tilt.ki_nm_per_rad_s, "tilt_kd": tilt.kd_nm_s_per_rad,
        "lqr_q_pos": g.lqr_pan.q_position, "lqr_q_vel": g.lqr_pan.q_velocity, "lqr_r": g.lqr_pan.r_torque,
    })
}

/// "2025-03-01T14:02:11.123Z" → "2025-03-01 14:02:11 UTC" (other text unchanged).
pub(super) fn human_date(rfc3339: &str) -> String {
    let b = rfc3339.as_bytes();
    // `get` slices only on character boundaries: a manifest's start time is
    // user-editable text and may hold any character anywhere.
    match (rfc3339.get(..10), rfc3339.get(11..19)) {
        (Some(date), Some(time)) if b.len() >= 19 && b[10] == b'T' && rfc3339.ends_with('Z') => {
            format!("{date} {time} UTC")
        }
        _ => rfc3339.to_string(),
    }
}

/// Gains as `key=value` pairs, nested keys dotted, numbers to 4 significant
/// digits: `{"pan": {"kp": 12.5}}` → `pan.kp=12.5`.
pub fn compact_gains(v: &Value) -> String {
    fn walk(prefix: &str, v: &Value, out: &mut Vec<String>) {
        match v {
            Value::Null => {}
            Value::Object(m) => {
                for (k, v) in m {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&key, v, out);
                }
            }
            leaf => {
                let text = leaf_text(leaf);
                if prefix.is_empty() {
                    out.push(text);
                } else {
                    out.push(format!("{prefix}={text}"));
                }
            }
        }
    }
    fn leaf_text(v: &Value) -> String {
        match v {
            Value::Number(n) => n.as_f64().map(|f| sig(f, 4)).unwrap_or_default(),
            Value::String(s) => s.clone(),
            Value::Array(a) => format!(
                "[{}]",
                a.iter().map(leaf_text).collect::<Vec<_>>().join(", ")
            ),
            Value::Object(_) => serde_json::to_string(v).unwrap_or_default(),
            other => other.to_string(),
        }
    }
    let mut out = Vec::new();
    walk("", v, &mut out);
    out.join(" ")
}

/// A number to `digits` significant digits, without trailing zeros; exponent
/// form for very small or large magnitudes.
pub fn sig(v: f64, digits: usize) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor() as i32;
    if !(-3..6).contains(&mag) {
        let s = format!("{:.*e}", digits.saturating_sub(1), v);
        return match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", trim_zeros(m)),
            None => s,
        };
    }
    let decimals = (digits as i32 - 1 - mag).max(0) as usize;
    trim_zeros(&format!("{v:.decimals$}"))
}

pub(super) fn trim_zeros(s: &str) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s.to_string()
    }
}
