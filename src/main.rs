//! `netinspect`: the command-line front end (mission launcher, tools, benchmarks).

fn main() -> anyhow::Result<()> {
    netinspect_tools::cli::main()
}
