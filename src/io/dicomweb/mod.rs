//! DICOMweb (PS3.18): studies and series found with QIDO-RS, a series
//! retrieved with WADO-RS into the [`cache`], then read by the same DICOM
//! loader as a folder (structure check, grouping, warnings).
//!
//! A series is named by its WADO-RS URL, `<server>/studies/<uid>/series/<uid>`.
//! Its instances are listed with QIDO-RS and fetched a few at a time, each
//! as `multipart/related` in the transfer syntax it is stored in.

mod cache;
mod json;
mod multipart;

pub use cache::{Cache, DEFAULT_MAX_BYTES as DEFAULT_CACHE_BYTES};

use super::{LoadError, LoadOptions, http};
use crate::volume::Volume;
use json::tag;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

/// Basic credentials: the user name …
pub const USER_VAR: &str = "PENUMBRA_DICOMWEB_USER";
/// … and its password.
pub const PASSWORD_VAR: &str = "PENUMBRA_DICOMWEB_PASSWORD";
/// A bearer token (used instead of the user and password when set).
pub const TOKEN_VAR: &str = "PENUMBRA_DICOMWEB_TOKEN";
/// The cache's size cap, e.g. `10GiB` (default 4 GiB).
pub const CACHE_MAX_VAR: &str = "PENUMBRA_DICOMWEB_CACHE_MAX";

/// Instances fetched at once.
const PARALLEL_DOWNLOADS: usize = 4;

/// How to reach a server.
#[derive(Clone, Debug)]
pub struct NetworkOptions {
    pub connect_timeout: Duration,
    /// For the answer to start and for each read of it.
    pub read_timeout: Duration,
    /// Skip TLS certificate verification (only when asked).
    pub insecure: bool,
    pub credentials: Credentials,
    /// The server (`scheme://host[:port]`, see [`origin`]) the credentials
    /// were given for: no other receives them. `None`: any (the environment's).
    pub credentials_for: Option<String>,
    pub cache: Cache,
}

impl Default for NetworkOptions {
    /// Timeouts of 10 s to connect and 60 s per read, credentials from the
    /// environment, the user's cache folder.
    fn default() -> Self {
        let max = std::env::var(CACHE_MAX_VAR)
            .ok()
            .and_then(|v| super::parse_bytes(&v).ok())
            .unwrap_or(cache::DEFAULT_MAX_BYTES);
        NetworkOptions {
            connect_timeout: Duration::from_secs(10),
            read_timeout: Duration::from_secs(60),
            insecure: false,
            credentials: Credentials::from_env(),
            credentials_for: None,
            cache: Cache::new(Cache::default_root(), max),
        }
    }
}

/// What the client sends to authenticate. Debug output never shows the secret.
#[derive(Clone, Default)]
pub enum Credentials {
    #[default]
    None,
    Basic {
        user: String,
        password: String,
    },
    Bearer(String),
}

impl Credentials {
    /// [`TOKEN_VAR`], else [`USER_VAR`] with [`PASSWORD_VAR`], else none.
    pub fn from_env() -> Credentials {
        let var = |name| std::env::var(name).ok().filter(|v: &String| !v.is_empty());
        if let Some(token) = var(TOKEN_VAR) {
            return Credentials::Bearer(token);
        }
        match var(USER_VAR) {
            Some(user) => Credentials::Basic { user, password: var(PASSWORD_VAR).unwrap_or_default() },
            None => Credentials::None,
        }
    }
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Credentials::None => write!(f, "None"),
            Credentials::Basic { user, .. } => write!(f, "Basic {{ user: {user:?}, password: \"***\" }}"),
            Credentials::Bearer(_) => write!(f, "Bearer(\"***\")"),
        }
    }
}

/// Whether `text` is an http(s) URL rather than a path.
pub fn is_url(text: &str) -> bool {
    let lower = text.get(..8).unwrap_or(text).to_ascii_lowercase();
    lower.starts_with("http://") || lower.starts_with("https://")
}

/// A server's DICOMweb root, `http(s)://host[:port]/path`, without a
/// trailing slash. Credentials in it are refused: they would end up in
/// shell histories, settings and logs.
fn server_root(url: &str) -> Result<String, String> {
    if !is_url(url) {
        return Err("not an http:// or https:// URL".to_string());
    }
    let after_scheme = &url[url.find("://").expect("an http(s) URL") + 3..];
    let authority = after_scheme.split(['/', '?', '#']).next().unwrap_or("");
    // Anywhere: a password may itself hold '/' or '@' (UIDs never do).
    if url.contains('@') {
        return Err(format!(
            "credentials in the URL are refused: set {USER_VAR} and {PASSWORD_VAR}, or {TOKEN_VAR}, instead"
        ));
    }
    if authority.is_empty() {
        return Err("the URL names no host".to_string());
    }
    if url.contains(['?', '#']) {
        return Err("a DICOMweb URL takes no query or fragment".to_string());
    }
    Ok(url.trim_end_matches('/').to_string())
}

/// A URL's `scheme://host[:port]`, lower case: who would receive a request.
pub fn origin(url: &str) -> Option<String> {
    let scheme_end = url.find("://")?;
    let rest = &url[scheme_end + 3..];
    let authority = rest.split(['/', '?', '#']).next()?;
    let host = authority.rsplit('@').next()?;
    Some(format!("{}://{}", &url[..scheme_end], host).to_ascii_lowercase())
}

/// The URL as messages show it: without credentials.
fn shown(url: &str) -> String {
    // Up to the last '@': a password may itself hold '/' or '@'.
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => format!("{}{}", &url[..s + 3], &url[at + 1..]),
        _ => url.to_string(),
    }
}

/// A DICOM UID: digits and dots, at most 64 characters (which also keeps
/// the cache's folder names harmless).
fn is_uid(text: &str) -> bool {
    (1..=64).contains(&text.len())
        && text.bytes().all(|b| b.is_ascii_digit() || b == b'.')
        && !text.starts_with('.')
        && !text.ends_with('.')
}

/// A series' WADO-RS URL, `<root>/studies/<uid>/series/<uid>`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SeriesUrl {
    /// The server's DICOMweb root.
    pub root: String,
    pub study: String,
    pub series: String,
}

impl SeriesUrl {
    pub fn parse(url: &str) -> Result<SeriesUrl, String> {
        let full = server_root(url)?;
        let parts: Vec<&str> = full.rsplitn(5, '/').collect();
        match parts.as_slice() {
            [series, "series", study, "studies", root] if is_uid(study) && is_uid(series) => {
                Ok(SeriesUrl { root: root.to_string(), study: study.to_string(), series: series.to_string() })
            }
            [_, "series", _, "studies", _] => Err("the study or series UID in the URL is not a DICOM UID".to_string()),
            _ => Err("not a DICOMweb series URL (…/studies/<study UID>/series/<series UID>)".to_string()),
        }
    }

    pub fn url(&self) -> String {
        format!("{}/studies/{}/series/{}", self.root, self.study, self.series)
    }
}

impl std::fmt::Display for SeriesUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.url())
    }
}

impl LoadError {
    /// A failure at `url` (shown without credentials).
    pub fn remote(url: &str, reason: impl Into<String>) -> LoadError {
        LoadError::Remote { url: shown(url), reason: reason.into() }
    }
}

/// What to search for; empty fields match everything.
#[derive(Clone, Debug, Default)]
pub struct StudyQuery {
    /// Part of the patient's name or ID (`*` and `?` are wildcards; without
    /// them the text may appear anywhere). Case does not matter.
    pub patient: Option<String>,
    /// A modality in the study (CT, MR, US, …).
    pub modality: Option<String>,
    /// `YYYYMMDD` or a range `YYYYMMDD-YYYYMMDD` (either end may be left open).
    pub study_date: Option<String>,
}

/// A study the server holds, with its series.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Study {
    pub study_uid: String,
    pub patient_name: String,
    pub patient_id: String,
    /// As DICOM has it, `YYYYMMDD`.
    pub study_date: String,
    pub description: String,
    pub series: Vec<Series>,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Series {
    pub series_uid: String,
    pub modality: String,
    pub description: String,
    /// How many instances the series holds.
    pub instances: u64,
    /// Its WADO-RS URL: what every loading command opens.
    pub url: String,
}

/// A DICOM date `YYYYMMDD` as `YYYY-MM-DD` (anything else as it is).
pub fn display_date(date: &str) -> String {
    match date.as_bytes() {
        [_, _, _, _, _, _, _, _] if date.bytes().all(|b| b.is_ascii_digit()) => {
            format!("{}-{}-{}", &date[..4], &date[4..6], &date[6..])
        }
        _ => date.to_string(),
    }
}

/// Checks a study date or range (`YYYYMMDD`, `YYYYMMDD-`, `-YYYYMMDD`, `A-B`).
pub fn parse_study_date(text: &str) -> Result<String, String> {
    let date = |d: &str| d.is_empty() || (d.len() == 8 && d.bytes().all(|b| b.is_ascii_digit()));
    let ok = match text.split_once('-') {
        Some((a, b)) => date(a) && date(b) && !(a.is_empty() && b.is_empty()),
        None => !text.is_empty() && date(text),
    };
    if ok { Ok(text.to_string()) } else { Err(format!("'{text}': give YYYYMMDD or YYYYMMDD-YYYYMMDD")) }
}

/// The studies at `server` (its DICOMweb root) matching `query`, each with
/// its series.
pub fn search(server: &str, query: &StudyQuery, network: &NetworkOptions) -> Result<Vec<Study>, LoadError> {
    let root = server_root(server).map_err(|why| LoadError::remote(server, why))?;
    let client = http::Client::new(network);
    let mut filters = vec![("includefield", tag::STUDY_DESCRIPTION.to_string())];
    if let Some(m) = &query.modality {
        filters.push(("ModalitiesInStudy", m.to_ascii_uppercase()));
    }
    if let Some(d) = &query.study_date {
        filters.push(("StudyDate", d.clone()));
    }
    // A name or an ID: one query each (QIDO has no "or"). Person names
    // match regardless of case on the server; IDs are also tried in
    // capitals, the usual case of IDs.
    let patient_filters: Vec<Option<(&str, String)>> = match &query.patient {
        None => vec![None],
        Some(text) => {
            let pattern = if text.contains(['*', '?']) { text.clone() } else { format!("*{text}*") };
            let mut f = vec![Some(("PatientName", pattern.clone())), Some(("PatientID", pattern.clone()))];
            if pattern.to_ascii_uppercase() != pattern {
                f.push(Some(("PatientID", pattern.to_ascii_uppercase())));
            }
            f
        }
    };
    let mut studies: Vec<Study> = Vec::new();
    for patient in patient_filters {
        let mut all = filters.clone();
        all.extend(patient);
        let url = format!("{root}/studies?{}", query_string(&all));
        for d in qido(&client, &url)? {
            let Some(study_uid) = json::text(&d, tag::STUDY_UID).filter(|u| is_uid(u)) else {
                return Err(LoadError::remote(&url, "a study in the answer has no valid Study Instance UID"));
            };
            if studies.iter().any(|s| s.study_uid == study_uid) {
                continue;
            }
            let field = |t| json::text(&d, t).unwrap_or_default();
            studies.push(Study {
                patient_name: field(tag::PATIENT_NAME),
                patient_id: field(tag::PATIENT_ID),
                study_date: field(tag::STUDY_DATE),
                description: field(tag::STUDY_DESCRIPTION),
                series: Vec::new(),
                study_uid,
            });
        }
    }
    for study in &mut studies {
        study.series = series_of(&client, &root, &study.study_uid)?;
    }
    Ok(studies)
}

/// A study's series (QIDO-RS), with their instance counts.
fn series_of(client: &http::Client, root: &str, study: &str) -> Result<Vec<Series>, LoadError> {
    let fields = [("includefield", tag::SERIES_DESCRIPTION.into()), ("includefield", tag::SERIES_INSTANCES.into())];
    let url = format!("{root}/studies/{study}/series?{}", query_string(&fields));
    let mut series = Vec::new();
    for d in qido(client, &url)? {
        let Some(series_uid) = json::text(&d, tag::SERIES_UID).filter(|u| is_uid(u)) else {
            return Err(LoadError::remote(&url, "a series in the answer has no valid Series Instance UID"));
        };
        let at = SeriesUrl { root: root.to_string(), study: study.to_string(), series: series_uid.clone() };
        let instances = match json::count(&d, tag::SERIES_INSTANCES) {
            Some(n) => n,
            None => instance_uids(client, &at)?.len() as u64,
        };
        series.push(Series {
            modality: json::text(&d, tag::MODALITY).unwrap_or_default(),
            description: json::text(&d, tag::SERIES_DESCRIPTION).unwrap_or_default(),
            instances,
            url: at.url(),
            series_uid,
        });
    }
    Ok(series)
}

/// The datasets of a QIDO-RS answer at `url`.
fn qido(client: &http::Client, url: &str) -> Result<Vec<serde_json::Map<String, serde_json::Value>>, LoadError> {
    let response = client.get(url, "application/dicom+json")?;
    // Search answers are small; a huge one is a broken server.
    let body = client.body(url, response, &http::Budget::new(256 << 20), &|| false)?;
    json::datasets(&body).map_err(|why| LoadError::remote(url, why))
}

/// The SOP Instance UIDs of a series, as QIDO-RS lists them.
fn instance_uids(client: &http::Client, series: &SeriesUrl) -> Result<Vec<String>, LoadError> {
    let url = format!("{series}/instances");
    qido(client, &url)?
        .iter()
        .map(|d| {
            json::text(d, tag::SOP_INSTANCE_UID)
                .filter(|u| is_uid(u))
                .ok_or_else(|| LoadError::remote(&url, "an instance in the answer has no valid SOP Instance UID"))
        })
        .collect()
}

/// How many instances QIDO-RS says the series holds, where it says.
fn announced_instances(client: &http::Client, series: &SeriesUrl) -> Result<Option<u64>, LoadError> {
    let url = format!(
        "{}/studies/{}/series?SeriesInstanceUID={}&includefield={}",
        series.root,
        series.study,
        series.series,
        tag::SERIES_INSTANCES
    );
    let answer = qido(client, &url)?;
    Ok(answer
        .iter()
        .find(|d| json::text(d, tag::SERIES_UID).as_deref() == Some(series.series.as_str()))
        .and_then(|d| json::count(d, tag::SERIES_INSTANCES)))
}

/// Loads the series at `url` (a WADO-RS series URL): from the cache when
/// it holds it, else retrieved into it first.
pub fn load(url: &str, options: &LoadOptions) -> Result<Volume, LoadError> {
    let series = SeriesUrl::parse(url).map_err(|why| LoadError::remote(url, why))?;
    let folder = retrieve(&series, options)?;
    let shown_url = series.url();
    super::dicom::load(&[folder], options).map_err(|e| match e {
        LoadError::Cancelled { .. } => LoadError::Cancelled { path: shown_url.into() },
        other => LoadError::remote(&shown_url, format!("retrieved, but {}", super::error_chain(&other))),
    })
}

/// The series' folder in the cache, retrieved first when it is not there.
pub fn retrieve(series: &SeriesUrl, options: &LoadOptions) -> Result<std::path::PathBuf, LoadError> {
    let network = &options.network;
    let cache = &network.cache;
    if let Some(dir) = cache.lookup(&series.study, &series.series) {
        return Ok(dir);
    }
    let client = http::Client::new(network);
    let uids = instance_uids(&client, series)?;
    let listed = format!("{series}/instances");
    if uids.is_empty() {
        return Err(LoadError::remote(
            &listed,
            "the server lists no instances in this series (is the series UID right?)",
        ));
    }
    if let Some(n) = announced_instances(&client, series)?
        && (uids.len() as u64) < n
    {
        return Err(LoadError::remote(
            &listed,
            format!("the server announced {n} instances in this series but lists only {}", uids.len()),
        ));
    }
    let partial = cache.begin(&series.series).map_err(|e| {
        LoadError::remote(&series.url(), format!("cannot write the cache at {}: {e}", cache.root().display()))
    })?;
    download(&client, series, &uids, partial.dir(), options)?;
    cache.commit(partial, &series.study, &series.series).map_err(|e| {
        LoadError::remote(&series.url(), format!("cannot write the cache at {}: {e}", cache.root().display()))
    })
}

/// Fetches every instance into `dir`, a few at a time; the first failure
/// stops the others.
fn download(
    client: &http::Client,
    series: &SeriesUrl,
    uids: &[String],
    dir: &std::path::Path,
    options: &LoadOptions,
) -> Result<(), LoadError> {
    // The answers held in memory at once stay within the ceiling; each
    // goes to disk as it arrives (the cache, not memory, holds the series).
    let budget = http::Budget::new(super::memory_limit(options).0);
    let next = AtomicUsize::new(0);
    let done = AtomicU64::new(0);
    let failed = AtomicBool::new(false);
    let first_error: Mutex<Option<LoadError>> = Mutex::new(None);
    // A failure or the user's cancel stops every worker's read.
    let stop = || failed.load(Ordering::Relaxed) || options.cancelled();
    let total = uids.len() as u64;
    options.report("downloading", 0, total);
    std::thread::scope(|scope| {
        for _ in 0..PARALLEL_DOWNLOADS.min(uids.len()) {
            scope.spawn(|| {
                while !failed.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(uid) = uids.get(i) else { break };
                    let path = dir.join(format!("{uid}.dcm"));
                    if let Err(e) = instance(client, series, uid, &budget, &stop, &path) {
                        if !failed.swap(true, Ordering::Relaxed) {
                            *first_error.lock().expect("no worker panics holding it") = Some(e);
                        }
                        break;
                    }
                    let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                    options.report("downloading", n, total);
                }
            });
        }
    });
    match first_error.into_inner().expect("the workers have ended") {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// One instance (WADO-RS, as stored: `transfer-syntax=*`) written to `path`.
fn instance(
    client: &http::Client,
    series: &SeriesUrl,
    uid: &str,
    budget: &http::Budget,
    stop: &dyn Fn() -> bool,
    path: &std::path::Path,
) -> Result<(), LoadError> {
    let url = format!("{series}/instances/{uid}");
    let response = client.get(&url, "multipart/related; type=\"application/dicom\"; transfer-syntax=*")?;
    let content_type =
        response.headers().get("content-type").and_then(|v| v.to_str().ok()).unwrap_or_default().to_string();
    let boundary = multipart::boundary(&content_type).map_err(|why| LoadError::remote(&url, why))?;
    let body = client.body(&url, response, budget, stop)?;
    let written = dicom_part(&url, &body, &boundary)
        .and_then(|part| std::fs::write(path, part).map_err(|e| LoadError::io(path, e)));
    budget.release(body.len() as u64);
    written
}

/// The one DICOM file of a multipart answer.
fn dicom_part<'a>(url: &str, body: &'a [u8], boundary: &str) -> Result<&'a [u8], LoadError> {
    let parts = multipart::parts(body, boundary).map_err(|why| LoadError::remote(url, why))?;
    let mut dicom = parts
        .into_iter()
        .filter(|p| p.content_type.as_deref().is_none_or(|t| t.to_ascii_lowercase().starts_with("application/dicom")));
    let (Some(part), None) = (dicom.next(), dicom.next()) else {
        return Err(LoadError::remote(url, "the answer does not hold exactly one DICOM instance"));
    };
    // Part 10 files start with a 128-byte preamble and "DICM".
    if part.body.len() < 132 || &part.body[128..132] != b"DICM" {
        return Err(LoadError::remote(url, "the instance sent is not a DICOM file (no DICM after the preamble)"));
    }
    Ok(part.body)
}

/// `key=value&…`, values percent-encoded but for `*` and `?` (QIDO's
/// wildcards) and `^` (person names' separator: Orthanc 1.10 does not
/// decode `%5E`, and `^` passes in a query unencoded).
fn query_string(pairs: &[(&str, String)]) -> String {
    let encode = |v: &str| {
        v.bytes()
            .map(|b| match b {
                b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' | b'*' | b'?' | b'^' => {
                    (b as char).to_string()
                }
                _ => format!("%{b:02X}"),
            })
            .collect::<String>()
    };
    pairs.iter().map(|(k, v)| format!("{k}={}", encode(v))).collect::<Vec<_>>().join("&")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_urls_are_recognised_and_checked() {
        let s = SeriesUrl::parse("http://127.0.0.1:8042/dicom-web/studies/1.2.3/series/1.2.3.4/").unwrap();
        assert_eq!(s.root, "http://127.0.0.1:8042/dicom-web");
        assert_eq!((s.study.as_str(), s.series.as_str()), ("1.2.3", "1.2.3.4"));
        assert_eq!(s.url(), "http://127.0.0.1:8042/dicom-web/studies/1.2.3/series/1.2.3.4");
        assert!(SeriesUrl::parse("https://pacs/studies/1.2/series/..").unwrap_err().contains("not a DICOM UID"));
        assert!(SeriesUrl::parse("https://pacs/data/volume.ome.zarr").unwrap_err().contains("not a DICOMweb series"));
        assert!(SeriesUrl::parse("https://pacs/studies/1.2/series/1.3?x=1").unwrap_err().contains("no query"));
        let with_password = "https://alice:hunter2@pacs/studies/1.2/series/1.3";
        let why = SeriesUrl::parse(with_password).unwrap_err();
        assert!(why.contains("refused") && !why.contains("hunter2"), "{why}");
        let e = LoadError::remote(with_password, "x").to_string();
        assert!(!e.contains("hunter2") && e.contains("https://pacs/studies"), "{e}");
        // Passwords holding '/' or '@' are refused and never shown either.
        for url in ["https://alice:pa/ss@pacs/studies/1.2/series/1.3", "https://alice:p@ss@pacs/studies/1.2/series/1.3"]
        {
            assert!(SeriesUrl::parse(url).unwrap_err().contains("refused"), "{url}");
            let e = LoadError::remote(url, "x").to_string();
            assert!(!e.contains("ss@") && !e.contains("pa/ss") && e.contains("https://pacs/studies"), "{e}");
        }
        assert!(is_url("HTTPS://x") && !is_url("/data/http:/x") && !is_url("ht"));
        assert_eq!(origin("HTTPS://Pacs:8443/dicom-web/studies").as_deref(), Some("https://pacs:8443"));
    }

    #[test]
    fn study_dates_and_query_strings() {
        for good in ["20240102", "20240101-20241231", "-20240101", "20240101-"] {
            assert_eq!(parse_study_date(good).as_deref(), Ok(good));
        }
        for bad in ["2024", "-", "2024-01-02", "20240101-2024"] {
            assert!(parse_study_date(bad).is_err(), "{bad}");
        }
        let q = query_string(&[("PatientName", "*Doe^J ane*".into()), ("StudyDate", "20240101-".into())]);
        assert_eq!(q, "PatientName=*Doe^J%20ane*&StudyDate=20240101-");
        assert_eq!(display_date("20240102"), "2024-01-02");
        assert_eq!(display_date("2024"), "2024");
    }

    #[test]
    fn secrets_stay_out_of_debug_output() {
        let c = Credentials::Basic { user: "alice".into(), password: "hunter2".into() };
        let shown = format!("{:?}", NetworkOptions { credentials: c, ..NetworkOptions::default() });
        assert!(!shown.contains("hunter2") && shown.contains("alice"), "{shown}");
        assert!(!format!("{:?}", Credentials::Bearer("tok3n".into())).contains("tok3n"));
    }
}
