// Placeholder until the owner of `export_gltf` fills it in; never shipped as done.
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`export_gltf` is not implemented yet")
}
