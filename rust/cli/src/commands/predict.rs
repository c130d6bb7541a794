// Placeholder until the owner of `predict` fills it in; never shipped as done.
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`predict` is not implemented yet")
}
