//! `penumbra pacs search`: the studies and series a DICOMweb server holds.

use super::input::NetworkArgs;
use anyhow::Result;
use clap::{Args, Subcommand};
use penumbra::io::dicomweb::{self, Study, StudyQuery};

#[derive(Args)]
pub struct PacsArgs {
    #[command(subcommand)]
    command: PacsCommand,
}

#[derive(Subcommand)]
enum PacsCommand {
    /// Studies and their series on a DICOMweb server (QIDO-RS), each series
    /// with the URL that every loading command opens.
    Search(SearchArgs),
}

#[derive(Args)]
struct SearchArgs {
    /// The server's DICOMweb root, e.g. http://127.0.0.1:8042/dicom-web.
    #[arg(long, value_name = "URL")]
    server: String,
    /// Part of the patient's name or ID, any case (`*` and `?` are wildcards).
    #[arg(long, value_name = "TEXT")]
    patient: Option<String>,
    /// A modality in the study: CT, MR, US, …
    #[arg(long, value_name = "M", value_parser = parse_modality)]
    modality: Option<String>,
    /// A study date or range; either end may be left open (-20231231).
    #[arg(long, value_name = "YYYYMMDD[-YYYYMMDD]", value_parser = dicomweb::parse_study_date, allow_hyphen_values = true)]
    study_date: Option<String>,
    /// An array of studies as JSON on stdout.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    network: NetworkArgs,
}

fn parse_modality(s: &str) -> Result<String, String> {
    let ok = (1..=16).contains(&s.len()) && s.bytes().all(|b| b.is_ascii_alphanumeric());
    if ok { Ok(s.to_ascii_uppercase()) } else { Err(format!("'{s}': give a DICOM modality such as CT, MR or US")) }
}

pub fn run(args: PacsArgs) -> Result<()> {
    let PacsCommand::Search(args) = args.command;
    let query = StudyQuery { patient: args.patient, modality: args.modality, study_date: args.study_date };
    let studies = dicomweb::search(&args.server, &query, &args.network.options())?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&studies)?);
    } else {
        print!("{}", table(&studies));
    }
    let n = studies.len();
    eprintln!("{n} stud{} found", if n == 1 { "y" } else { "ies" });
    Ok(())
}

/// A study per paragraph, a series per line with its URL on the next.
fn table(studies: &[Study]) -> String {
    let mut out = String::new();
    for s in studies {
        let mut head = format!("{} (ID {})", s.patient_name, s.patient_id);
        if !s.study_date.is_empty() {
            head += &format!(", {}", dicomweb::display_date(&s.study_date));
        }
        if !s.description.is_empty() {
            head += &format!(", \"{}\"", s.description);
        }
        out += &format!("{head}\n  study {}\n", s.study_uid);
        for r in &s.series {
            out +=
                &format!("  {:<4} {:>5} instances  \"{}\"\n       {}\n", r.modality, r.instances, r.description, r.url);
        }
    }
    out
}
