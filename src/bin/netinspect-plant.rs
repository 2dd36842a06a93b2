//! The `plant` process: a thin main around `netinspect_plant::process::run`.

use anyhow::Context;

fn main() -> anyhow::Result<()> {
    netinspect_runtime::init_logging("plant");
    netinspect_runtime::shutdown::install();
    let args = netinspect_runtime::args::ProcessArgs::from_env()?;
    let cfg = netinspect_config::Config::from_resolved_file(&args.config)
        .with_context(|| format!("plant: loading {}", args.config.display()))?;
    netinspect_plant::process::run(&args, &cfg).context("plant")?;
    Ok(())
}
