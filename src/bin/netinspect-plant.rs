//! The `plant` process: [`netinspect_plant::process::run`] in the runtime's process main.

fn main() -> std::process::ExitCode {
    netinspect_runtime::process_main("plant", netinspect_plant::process::run)
}
