//! The `detector` process: [`netinspect_detector::process::run`] in the runtime's process main.

fn main() -> std::process::ExitCode {
    netinspect_runtime::process_main("detector", netinspect_detector::process::run)
}
