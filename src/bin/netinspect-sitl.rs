//! The ArduSub-like simulator: [`netinspect_plant::sitl::run`] in the runtime's process main.

fn main() -> std::process::ExitCode {
    netinspect_runtime::process_main("sitl", netinspect_plant::sitl::run)
}
