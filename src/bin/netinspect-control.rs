//! The `control` process: [`netinspect_control::process::run`] in the runtime's process main.

fn main() -> std::process::ExitCode {
    netinspect_runtime::process_main("control", netinspect_control::process::run)
}
