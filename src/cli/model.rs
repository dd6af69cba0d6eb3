//! `ergostream model`: show or export the body model.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Subcommand, ValueEnum};

use super::BodyArgs;
use ergostream::model::{inertia, urdf, Model};
use ergostream::support::files;

#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Frames, segments, masses and named joints.
    Show {
        #[command(flatten)]
        body: BodyArgs,
    },
    /// Write the model as URDF or as a model file.
    Export {
        #[command(flatten)]
        body: BodyArgs,
        #[arg(long, value_enum)]
        format: ExportFormat,
        /// Output file (default: standard output).
        #[arg(long, short)]
        output: Option<PathBuf>,
        /// Replace an existing output file.
        #[arg(long, requires = "output")]
        force: bool,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ExportFormat {
    Urdf,
    Toml,
}

pub fn run(command: ModelCommand) -> Result<()> {
    match command {
        ModelCommand::Show { body } => show(&body.build()?, &mut std::io::stdout().lock()),
        ModelCommand::Export {
            body,
            format,
            output,
            force,
        } => {
            if let Some(path) = &output {
                let inputs: Vec<&Path> = body.model.as_deref().into_iter().collect();
                files::check_outputs(&inputs, &[path], force)?;
            }
            let model = body.build()?;
            let text = match format {
                ExportFormat::Urdf => urdf::to_urdf(&model),
                ExportFormat::Toml => model.file.to_toml(),
            };
            match output {
                Some(path) => {
                    let mut out = files::Output::create(&path)?;
                    out.write_all(text.as_bytes())
                        .with_context(|| format!("writing {}", path.display()))?;
                    Ok(out.commit()?)
                }
                None => Ok(std::io::stdout().lock().write_all(text.as_bytes())?),
            }
        }
    }
}

fn show(model: &Model, out: &mut impl Write) -> Result<()> {
    writeln!(
        out,
        "model {} ({} frames, {} joint variables)",
        model.name,
        model.n_frames(),
        model.nv()
    )?;
    if let Some(s) = &model.file.subject {
        writeln!(
            out,
            "subject {}: {:.3} m, {:.2} kg, {}{}",
            s.name,
            s.stature_m,
            s.mass_kg,
            s.sex,
            s.age_years.map(|a| format!(", {a} years")).unwrap_or_default()
        )?;
    }
    writeln!(
        out,
        "\nframes (modified DH: Rx(alpha) Dx(a) Rz(theta_offset + q) Dz(d); m, rad)"
    )?;
    writeln!(
        out,
        "{:>3} {:>6}  {:<22} {:>9} {:>8} {:>9} {:>8}  variable (+ means)",
        "id", "parent", "name", "alpha", "a", "theta0", "d"
    )?;
    let lengths = model.file.length_map();
    for f in &model.file.frames {
        let ev = |s: &ergostream::model::Scalar| s.eval(&lengths).unwrap_or(f64::NAN);
        writeln!(
            out,
            "{:>3} {:>6}  {:<22} {:>9.4} {:>8.4} {:>9.4} {:>8.4}  {}",
            f.id,
            f.parent,
            f.name,
            ev(&f.alpha),
            ev(&f.a),
            ev(&f.theta_offset),
            ev(&f.d),
            f.q.as_ref().map_or("fixed".to_string(), |q| format!(
                "q: {} (+ {})",
                q.motion, q.positive
            ))
        )?;
    }
    writeln!(
        out,
        "\nsegments (centre of mass in the segment's frame, m; principal moments about it, kg m^2)"
    )?;
    writeln!(
        out,
        "{:<16} {:>5} {:>8}  {:>27}  {:>30}",
        "name", "frame", "mass kg", "com", "principal moments"
    )?;
    for s in &model.segments {
        let (moments, _) = inertia::principal(&s.inertia_com);
        writeln!(
            out,
            "{:<16} {:>5} {:>8.3}  ({:>7.4}, {:>7.4}, {:>7.4})  ({:.5}, {:.5}, {:.5})",
            s.name, s.frame, s.mass, s.com.x, s.com.y, s.com.z, moments.x, moments.y, moments.z
        )?;
    }
    let total = model.total_mass();
    write!(out, "total mass {total:.3} kg")?;
    if let Some(s) = &model.file.subject {
        let diff = total - s.mass_kg;
        if diff.abs() > 1e-9 {
            write!(out, " ({diff:+.3} kg against the subject's {:.2} kg", s.mass_kg)?;
            if s.name == "paper" {
                write!(out, ": the paper's table 3 applies its ratios to 80 kg")?;
            }
            write!(out, ")")?;
        } else {
            write!(out, " (= body mass)")?;
        }
    }
    writeln!(out)?;
    writeln!(
        out,
        "\njoints (outputs in N m; `valid` says when the loads are physically meaningful; angles sign * q_frame, rad; degrees in files)"
    )?;
    for (ji, j) in model.joints.iter().enumerate() {
        writeln!(
            out,
            "{:<15} frames {:<14} valid: {}",
            j.name,
            format!("{:?}", j.frames),
            j.valid
        )?;
        for o in model.outputs.iter().filter(|o| o.joint == ji) {
            writeln!(
                out,
                "    load  {:<32} = {}n{}.{}   + = {}",
                o.name,
                if o.sign < 0.0 { "-" } else { " " },
                o.frame,
                ["x", "y", "z"][o.axis],
                o.positive
            )?;
        }
        for a in model.angles.iter().filter(|a| a.joint == ji) {
            writeln!(
                out,
                "    angle {:<32} = {}q{:<5} + = {}",
                a.name,
                if a.sign < 0.0 { "-" } else { " " },
                a.frame,
                a.positive
            )?;
        }
    }
    if !model.load_frames.is_empty() {
        writeln!(
            out,
            "\nhand load split equally over frames {:?}",
            model.load_frames
        )?;
    }
    Ok(())
}
