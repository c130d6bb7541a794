// Placeholder until the owner of `eval` fills it in; never shipped as done.
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`eval` is not implemented yet")
}
