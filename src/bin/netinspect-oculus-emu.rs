//! The Oculus M-series device emulator: [`netinspect_sonar::oculus_emu::run`] in the runtime's process main.

fn main() -> std::process::ExitCode {
    netinspect_runtime::process_main("oculus-emu", netinspect_sonar::oculus_emu::run)
}
