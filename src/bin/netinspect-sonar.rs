//! The `sonar` process: a thin main around `netinspect_sonar::process::run`.

use anyhow::Context;

fn main() -> anyhow::Result<()> {
    netinspect_runtime::init_logging("sonar");
    netinspect_runtime::shutdown::install();
    // Real-time priority / CPU affinity from NETINSPECT_RT_PRIORITY, NETINSPECT_CPUS
    // (deploy/); what the OS refuses is logged once and the process runs on.
    netinspect_runtime::rt::setup("sonar")?;
    let args = netinspect_runtime::args::ProcessArgs::from_env()?;
    let cfg = netinspect_config::Config::from_resolved_file(&args.config)
        .with_context(|| format!("sonar: loading {}", args.config.display()))?;
    netinspect_sonar::process::run(&args, &cfg).context("sonar")?;
    Ok(())
}
