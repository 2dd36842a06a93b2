//! The offline tools of `netinspect`: the mission report and the comparison
//! with the thesis, offline detection and rendering, the centre-accuracy
//! study, benchmarks and the ABI dump. The live stack's sixth participant
//! (launcher, recorder, supervisor) is `netinspect-launcher`; the command
//! line is the root package's `src/cli.rs`.

pub mod abi;
pub mod accuracy;
pub mod bench;
pub mod convert;
pub mod looks;
pub mod offline;
pub mod pyenv;
pub mod report;
pub mod thesis;
