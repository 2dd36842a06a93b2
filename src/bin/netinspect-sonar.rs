//! The `sonar` process: [`netinspect_sonar::process::run`] in the runtime's process main.

fn main() -> std::process::ExitCode {
    netinspect_runtime::process_main("sonar", netinspect_sonar::process::run)
}
