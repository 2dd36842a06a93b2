//! The vehicle bridge: [`netinspect_bridge::node::run`] in the runtime's process main.

fn main() -> std::process::ExitCode {
    netinspect_runtime::process_main("bridge", netinspect_bridge::node::run)
}
