//! The `plant` process: a thin main around `netinspect_plant::process::run`.

use anyhow::Context;

fn main() -> anyhow::Result<()> {
    netinspect_runtime::init_logging("plant");
    netinspect_runtime::shutdown::install();
    // Real-time priority / CPU affinity from NETINSPECT_RT_PRIORITY, NETINSPECT_CPUS
    // (deploy/); what the OS refuses is logged once and the process runs on.
    netinspect_runtime::rt::setup("plant")?;
    let args = netinspect_runtime::args::ProcessArgs::from_env()?;
    let cfg = netinspect_config::Config::from_resolved_file(&args.config)
        .with_context(|| format!("plant: loading {}", args.config.display()))?;
    netinspect_plant::process::run(&args, &cfg).context("plant")?;
    Ok(())
}
