//! `netinspect`: the command-line front end (mission launcher, tools, benchmarks).

mod cli;

fn main() -> anyhow::Result<()> {
    cli::main()
}
