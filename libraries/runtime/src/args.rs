//! Command line shared by every process binary:
//! `--run NAME --config FILE [--realtime] [--participants a,b,c]`.

use crate::time::Mode;
use std::path::PathBuf;

/// Parsed process arguments.
#[derive(Debug, Clone)]
pub struct ProcessArgs {
    /// Run name.
    pub run: String,
    /// Resolved config file written by the launcher.
    pub config: PathBuf,
    /// Lockstep or realtime.
    pub mode: Mode,
    /// Lockstep participants plant waits for (plant only).
    pub participants: Vec<String>,
}

/// Errors in the process command line.
#[derive(Debug, thiserror::Error)]
pub enum ArgsError {
    /// A flag without its value.
    #[error("{0} needs a value")]
    MissingValue(String),
    /// An unknown flag.
    #[error("unknown argument `{0}` (expected --run NAME --config FILE [--realtime] [--participants LIST])")]
    Unknown(String),
    /// A required flag that is absent.
    #[error("missing required argument {0}")]
    Missing(&'static str),
}

impl ProcessArgs {
    /// Parses `std::env::args()`.
    pub fn from_env() -> Result<Self, ArgsError> {
        Self::parse(std::env::args().skip(1))
    }

    /// Parses an argument list (without the program name).
    pub fn parse(args: impl IntoIterator<Item = String>) -> Result<Self, ArgsError> {
        let mut it = args.into_iter();
        let (mut run, mut config, mut mode, mut participants) =
            (None, None, Mode::Lockstep, Vec::new());
        while let Some(a) = it.next() {
            match a.as_str() {
                "--run" => {
                    run = Some(
                        it.next()
                            .ok_or_else(|| ArgsError::MissingValue(a.clone()))?,
                    )
                }
                "--config" => {
                    config = Some(PathBuf::from(
                        it.next()
                            .ok_or_else(|| ArgsError::MissingValue(a.clone()))?,
                    ))
                }
                "--realtime" => mode = Mode::Realtime,
                "--participants" => {
                    let v = it
                        .next()
                        .ok_or_else(|| ArgsError::MissingValue(a.clone()))?;
                    participants = v
                        .split(',')
                        .filter(|s| !s.is_empty())
                        .map(str::to_string)
                        .collect();
                }
                _ => return Err(ArgsError::Unknown(a)),
            }
        }
        Ok(Self {
            run: run.ok_or(ArgsError::Missing("--run"))?,
            config: config.ok_or(ArgsError::Missing("--config"))?,
            mode,
            participants,
        })
    }
}
