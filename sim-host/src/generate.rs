//! `sim-host generate`: writes an N-agent scenario for scale studies.

use crate::cli::GenerateArgs;
use crate::input::InputError;

/// Writes the scenario `g` asks for (refusing to replace a file without `--force`).
pub fn generate(g: GenerateArgs) -> Result<(), InputError> {
    let spec = scenario::generate::Generate {
        agents: g.agents,
        chords: g.chords,
        seed: g.seed,
        duration: g.duration,
    };
    crate::outputs::check_file(&g.out, g.force)?;
    let (text, s) = scenario::generate::generate(&spec)?;
    crate::outputs::write_file(&g.out, text.as_bytes())?;
    report::say!(
        "wrote {} ({} agents, {} edges)",
        g.out.display(),
        s.agents.len(),
        s.edges().count()
    );
    Ok(())
}
