// Placeholder until the owner of `convert` fills it in; never shipped as done.
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`convert` is not implemented yet")
}
