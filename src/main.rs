//! The `ballstriker` binary: parse the command line, load the profile, pick the
//! rig, run one command (or the console). Library errors are typed; here at the
//! edge they become one line on stderr and exit status 2.

mod cli;

use clap::{Args, FromArgMatches, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "ballstriker",
    version,
    about = "Lab console and CLI for the automated ball-striking rig",
    long_about = "Lab console and CLI for the automated ball-striking rig.\n\
                  With no command, starts the console on the simulated rig."
)]
pub struct Cli {
    #[command(flatten)]
    pub global: GlobalArgs,
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Args, Debug, Clone)]
pub struct GlobalArgs {
    /// Rig profile: a name in profiles/ or a path to a .toml file.
    #[arg(
        long,
        global = true,
        default_value = "rpi-2006",
        value_name = "NAME|PATH"
    )]
    pub profile: String,
    /// Override a profile value for this run (repeatable), e.g. --set ball.mass_kg=0.0027.
    #[arg(long = "set", global = true, value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    /// Print exactly one JSON object on stdout.
    #[arg(long, global = true)]
    pub json: bool,
    /// The rig: "sim" (the simulated rig, default) or "serial:PATH[@BAUD]".
    #[arg(long, global = true, default_value = "sim")]
    pub rig: String,
    /// Run the simulated rig at wall-clock pace instead of simulated time.
    #[arg(long, global = true)]
    pub realtime: bool,
    /// The simulated rig's world: "perturbed" (the profile with each value in
    /// its [uncertainty] section drawn for the seed), "exact" (the world is
    /// the profile), or a world file in the profile's format.
    #[arg(
        long,
        global = true,
        default_value = "perturbed",
        value_name = "exact|perturbed|PATH"
    )]
    pub world: String,
    /// Set one of the simulated world's effects for this run (repeatable;
    /// `world` lists them), e.g. --world-set air.wind_mps=0.
    #[arg(long = "world-set", global = true, value_name = "KEY=VALUE")]
    pub world_set: Vec<String>,
    /// Seed for the simulated rig (default: the profile's sim.seed).
    #[arg(long, global = true, allow_negative_numbers = true, value_parser = cli::parse_u64)]
    pub seed: Option<u64>,
    /// Run commands: export the run's plot to this file (.png or .svg; other names are refused).
    /// `export`: the plot kind to draw.
    #[arg(long, global = true, value_name = "FILE|KIND")]
    pub plot: Option<PathBuf>,
    /// Diagnostic log level: off, error, warn, info, debug, trace. The
    /// console writes its log to trace.log in its run folder (default
    /// info); other commands write to stderr, only when this is given.
    #[arg(long, global = true, value_name = "LEVEL")]
    pub log_level: Option<String>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Validate or print a rig profile.
    #[command(subcommand)]
    Profile(ProfileCmd),
    /// Print the model's status (profile, key figures).
    Status,
    /// Print the simulated world's draw: each uncertain value, profile beside world.
    World,
    /// Predict a vertical launch: apex, and when and how fast the ball falls through the strike zone.
    Predict(cli::physics::PredictArgs),
    /// A struck ball's 2-D flight with drag, to the floor.
    Flight(cli::physics::FlightArgs),
    /// The pan-tilt model at a tilt: mass matrix, gravity, linearisation.
    Model(cli::physics::ModelArgs),
    /// LQR and Kalman gain design from a system file.
    #[command(subcommand)]
    Design(cli::design::DesignCmd),
    /// A closed-loop step on one axis of the current rig.
    Step(cli::servo::StepArgs),
    /// Sinusoid tracking on the pan.
    Track(cli::servo::TrackArgs),
    /// Plan a strike trajectory (E8) and check it against the limits.
    Trajectory(cli::servo::TrajectoryArgs),
    /// Model validation: the rig against the model with the same input.
    Validate(cli::servo::ValidateArgs),
    /// Friction identification.
    #[command(subcommand)]
    Ident(cli::ident::IdentCmd),
    /// Run the ball detector on a video, an image folder, a camera or the simulated camera.
    Vision(cli::vision::VisionArgs),
    /// Camera calibration.
    #[command(subcommand)]
    Calibrate(cli::vision::CalibrateCmd),
    /// Run logs.
    #[command(subcommand)]
    Logs(cli::logs::LogsCmd),
    /// Export a recorded run's plot.
    Export(cli::logs::ExportArgs),
    /// The interactive console.
    Tui(cli::tui::TuiArgs),
    /// Emulate the rig's controller board behind the serial protocol (on a pty or a port).
    Emulate(cli::device::EmulateArgs),
    /// List serial ports.
    Ports(cli::device::PortsArgs),
    /// Check this host for running a rig: ports, cameras, OpenCV, timing, terminal.
    Doctor(cli::device::DoctorArgs),
    /// One strike on the current rig: set the face, launch, track, plan, swing, land.
    Strike(cli::strike::StrikeArgs),
    /// Simulated-world experiments (Monte-Carlo strikes).
    #[command(subcommand)]
    Sim(cli::strike::SimCmd),
    /// The CLI's reference, generated from its definition.
    #[command(subcommand)]
    Docs(DocsCmd),
    /// Print the man page, ballstriker(1), in roff.
    Man,
    /// Print a shell completion script.
    Completions {
        /// The shell: bash, zsh or fish.
        #[arg(value_name = "SHELL", value_parser = ["bash", "zsh", "fish"])]
        shell: String,
    },
}

#[derive(Subcommand, Debug)]
pub enum DocsCmd {
    /// Print docs/cli.md: every command and flag, in Markdown.
    Cli,
}

#[derive(Subcommand, Debug)]
pub enum ProfileCmd {
    /// Validate a profile (by name or path; default: --profile).
    Check { name: Option<String> },
    /// Print the effective profile (with --set overrides applied).
    Show,
}

fn main() {
    let parsed = cli::docs::command()
        .try_get_matches()
        .and_then(|m| Cli::from_arg_matches(&m));
    let cli = match parsed {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            match e.kind() {
                ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
                    let _ = e.print();
                    std::process::exit(0);
                }
                _ => {
                    // The message up to clap's usage block, on one line (a
                    // missing argument is named on the line after the first).
                    let msg = e.to_string();
                    let first: Vec<&str> = msg
                        .lines()
                        .take_while(|l| !l.trim().is_empty())
                        .map(str::trim)
                        .collect();
                    let first = if first.is_empty() {
                        "bad arguments".to_string()
                    } else {
                        first.join(" ")
                    };
                    let first =
                        ballstriker::inputs::clip_to(first.trim_start_matches("error: "), 300);
                    eprintln!("ballstriker: {first}");
                    std::process::exit(2);
                }
            }
        }
    };
    // SIGINT, SIGTERM and SIGHUP stop runs cleanly (the rig disarmed first,
    // the run log finalised as interrupted) instead of killing the process.
    if let Err(e) = ballstriker::signals::install() {
        eprintln!("ballstriker: cannot catch signals: {e}");
    }
    std::process::exit(cli::run(cli));
}
