//! The `guidance` process: [`netinspect_guidance::process::run`] in the runtime's process main.

fn main() -> std::process::ExitCode {
    netinspect_runtime::process_main("guidance", netinspect_guidance::process::run)
}
