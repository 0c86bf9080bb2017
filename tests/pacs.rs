//! DICOMweb against a real Orthanc (`common::orthanc`) and against tiny
//! local servers that answer badly.

mod common;

use common::orthanc::{Orthanc, PASSWORD, USER, free_port};
use penumbra::io::dicomweb::{Cache, Credentials, NetworkOptions};
use penumbra::io::{self, LoadOptions};
use penumbra::phantom::PhantomKind;
use std::ffi::OsStr;
use std::io::{Read, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const LIMIT: Duration = Duration::from_secs(60);

/// A study of one series, written by penumbra and retagged for its patient.
struct Seeded {
    folder: PathBuf,
    volume: penumbra::volume::Volume,
}

fn seed(root: &Path, name: &str, kind: PhantomKind, dims: [usize; 3], patient: [&str; 4], modality: &str) -> Seeded {
    use dicom_core::{DataElement, VR, dicom_value};
    use dicom_dictionary_std::tags;
    let volume = kind.generate(dims);
    let folder = root.join(name);
    io::dicom::write_series(&volume, &folder, &io::dicom::DicomWriteOptions::default(), false).unwrap();
    let [patient_name, patient_id, date, description] = patient;
    for entry in std::fs::read_dir(&folder).unwrap() {
        common::edit_dicom(&entry.unwrap().path(), |obj| {
            obj.put(DataElement::new(tags::PATIENT_NAME, VR::PN, dicom_value!(Str, patient_name)));
            obj.put(DataElement::new(tags::PATIENT_ID, VR::LO, dicom_value!(Str, patient_id)));
            obj.put(DataElement::new(tags::STUDY_DATE, VR::DA, dicom_value!(Str, date)));
            obj.put(DataElement::new(tags::STUDY_DESCRIPTION, VR::LO, dicom_value!(Str, description)));
            obj.put(DataElement::new(tags::MODALITY, VR::CS, dicom_value!(Str, modality)));
        });
    }
    let volume = io::load(&folder, &LoadOptions::default()).unwrap();
    Seeded { folder, volume }
}

/// Two patients: a head CT stored uncompressed and an MR stored as JPEG
/// lossless (dcmtk's encoder; uncompressed where dcmtk is missing).
fn two_studies(orthanc: &Orthanc, root: &Path, test: &str) -> (Seeded, Seeded) {
    let ct =
        seed(root, "ct", PhantomKind::SheppLogan, [32, 28, 20], ["DOE^JANE", "PN-001", "20240102", "Head CT"], "CT");
    let mr = seed(
        root,
        "mr",
        PhantomKind::ShadowScene,
        [24, 20, 12],
        ["ROE^RICHARD", "PN-002", "20230615", "Knee MR"],
        "MR",
    );
    if let Some(dcmcjpeg) = common::tool("dcmcjpeg", test) {
        for entry in std::fs::read_dir(&mr.folder).unwrap() {
            let path = entry.unwrap().path();
            let out = path.with_extension("jpeg");
            common::run_tool(&dcmcjpeg, &[OsStr::new("+e1"), path.as_os_str(), out.as_os_str()]);
            std::fs::rename(&out, &path).unwrap();
        }
    }
    orthanc.store(&ct.folder);
    orthanc.store(&mr.folder);
    (ct, mr)
}

/// `penumbra args…` with the credentials and a private cache.
fn penumbra(args: &[&str], cache: &Path, credentials: Option<(&str, &str)>) -> (Option<i32>, String, String) {
    let mut cmd = common::penumbra();
    cmd.args(args).env("XDG_CACHE_HOME", cache).env_remove("PENUMBRA_DICOMWEB_TOKEN");
    match credentials {
        Some((user, password)) => cmd.env("PENUMBRA_DICOMWEB_USER", user).env("PENUMBRA_DICOMWEB_PASSWORD", password),
        None => cmd.env_remove("PENUMBRA_DICOMWEB_USER").env_remove("PENUMBRA_DICOMWEB_PASSWORD"),
    };
    common::run_command(&mut cmd, LIMIT)
}

fn search(orthanc: &Orthanc, cache: &Path, filters: &[&str]) -> Vec<serde_json::Value> {
    let server = orthanc.dicomweb();
    let mut args = vec!["pacs", "search", "--server", &server, "--json"];
    args.extend(filters);
    let (code, out, err) = penumbra(&args, cache, Some((USER, PASSWORD)));
    assert_eq!(code, Some(0), "pacs search {filters:?}: {err}");
    serde_json::from_str::<serde_json::Value>(&out).unwrap().as_array().unwrap().clone()
}

fn patients(studies: &[serde_json::Value]) -> Vec<&str> {
    let mut names: Vec<&str> = studies.iter().map(|s| s["patient_name"].as_str().unwrap()).collect();
    names.sort();
    names
}

#[test]
fn pacs_search_lists_what_orthanc_holds() {
    let test = "pacs_search_lists_what_orthanc_holds";
    let Some(orthanc) = Orthanc::start(test) else { return };
    let (tmp, cache) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (ct, _) = two_studies(&orthanc, tmp.path(), test);

    let all = search(&orthanc, cache.path(), &[]);
    assert_eq!(patients(&all), ["DOE^JANE", "ROE^RICHARD"]);
    let doe = all.iter().find(|s| s["patient_id"] == "PN-001").unwrap();
    assert_eq!(doe["study_date"], "20240102");
    assert_eq!(doe["description"], "Head CT");
    let series = doe["series"].as_array().unwrap();
    assert_eq!(series.len(), 1);
    assert_eq!(series[0]["modality"], "CT");
    assert_eq!(series[0]["instances"], 20);
    assert_eq!(series[0]["series_uid"].as_str(), ct.volume.series_uid());
    let url = format!(
        "{}/studies/{}/series/{}",
        orthanc.dicomweb(),
        doe["study_uid"].as_str().unwrap(),
        series[0]["series_uid"].as_str().unwrap()
    );
    assert_eq!(series[0]["url"], url.as_str());

    // Each filter alone; the patient's name or ID in any case.
    assert_eq!(patients(&search(&orthanc, cache.path(), &["--patient", "jane"])), ["DOE^JANE"]);
    assert_eq!(patients(&search(&orthanc, cache.path(), &["--patient", "pn-002"])), ["ROE^RICHARD"]);
    assert_eq!(patients(&search(&orthanc, cache.path(), &["--patient", "R*^RICH*"])), ["ROE^RICHARD"]);
    assert_eq!(patients(&search(&orthanc, cache.path(), &["--modality", "mr"])), ["ROE^RICHARD"]);
    assert_eq!(patients(&search(&orthanc, cache.path(), &["--study-date", "20240101-20241231"])), ["DOE^JANE"]);
    assert_eq!(patients(&search(&orthanc, cache.path(), &["--study-date", "-20231231"])), ["ROE^RICHARD"]);
    assert!(search(&orthanc, cache.path(), &["--patient", "nobody"]).is_empty());

    // The table names every series' URL on a line of its own.
    let (code, out, err) =
        penumbra(&["pacs", "search", "--server", &orthanc.dicomweb()], cache.path(), Some((USER, PASSWORD)));
    assert_eq!(code, Some(0), "{err}");
    assert!(out.lines().any(|l| l.trim() == url), "{out}");
    assert!(out.contains("DOE^JANE (ID PN-001), 2024-01-02, \"Head CT\""), "{out}");
    assert!(err.contains("2 studies found"), "{err}");
}

fn network(cache: &Path) -> NetworkOptions {
    NetworkOptions {
        credentials: Credentials::Basic { user: USER.into(), password: PASSWORD.into() },
        cache: Cache::new(cache.join("penumbra/dicomweb"), 1 << 30),
        ..NetworkOptions::default()
    }
}

fn series_url(orthanc: &Orthanc, volume: &penumbra::volume::Volume, cache: &Path) -> String {
    let uid = volume.series_uid().unwrap();
    let studies = search(orthanc, cache, &[]);
    let series = studies.iter().flat_map(|s| s["series"].as_array().unwrap()).find(|r| r["series_uid"] == uid).unwrap();
    series["url"].as_str().unwrap().to_string()
}

fn assert_same_volume(a: &penumbra::volume::Volume, b: &penumbra::volume::Volume, what: &str) {
    assert_eq!(a.dims(), b.dims(), "{what}: dims");
    assert_eq!(a.world_from_index(), b.world_from_index(), "{what}: geometry");
    assert_eq!(a.voxels().as_bytes(), b.voxels().as_bytes(), "{what}: stored values");
    assert_eq!(a.rescale(), b.rescale(), "{what}: rescale");
    assert_eq!(a.modality(), b.modality(), "{what}: modality");
    assert_eq!(a.series_uid(), b.series_uid(), "{what}: series UID");
}

#[test]
fn a_series_opened_by_its_url_is_the_series_on_disk() {
    let test = "a_series_opened_by_its_url_is_the_series_on_disk";
    let Some(orthanc) = Orthanc::start(test) else { return };
    let (tmp, cache) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (ct, mr) = two_studies(&orthanc, tmp.path(), test);
    let options = LoadOptions { network: network(cache.path()), ..Default::default() };
    for (seeded, what) in [(&ct, "uncompressed CT"), (&mr, "JPEG lossless MR")] {
        let url = series_url(&orthanc, &seeded.volume, cache.path());
        let remote = io::load(Path::new(&url), &options).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_same_volume(&remote, &seeded.volume, what);
        // Cached under its UIDs, complete, nothing partial beside it.
        let study = url.split("/studies/").nth(1).unwrap().split('/').next().unwrap();
        let folder = cache.path().join("penumbra/dicomweb").join(study).join(seeded.volume.series_uid().unwrap());
        assert_eq!(std::fs::read_dir(&folder).unwrap().count(), std::fs::read_dir(&seeded.folder).unwrap().count());
    }
    let leftovers: Vec<_> = std::fs::read_dir(cache.path().join("penumbra/dicomweb"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");

    // Every loading command takes the URL: info's JSON is the folder's.
    let url = series_url(&orthanc, &ct.volume, cache.path());
    let info = |input: &str| {
        let (code, out, err) = penumbra(&["info", "--json", input], cache.path(), Some((USER, PASSWORD)));
        assert_eq!(code, Some(0), "info {input}: {err}");
        let mut v: serde_json::Value = serde_json::from_str(&out).unwrap();
        v.as_object_mut().unwrap().remove("path");
        v
    };
    assert_eq!(info(&url), info(ct.folder.to_str().unwrap()));
    let png = tmp.path().join("ct.png");
    let (code, _, err) = penumbra(
        &["render", &url, "-o", png.to_str().unwrap(), "--size", "48x40", "--backend", "cpu"],
        cache.path(),
        Some((USER, PASSWORD)),
    );
    assert_eq!(code, Some(0), "render {url}: {err}");
    assert!(png.is_file());

    // Opened again, the series comes from the cache: the server is gone.
    drop(orthanc);
    let again = io::load(Path::new(&url), &options).unwrap();
    assert_same_volume(&again, &ct.volume, "from the cache");
}

/// No series folder and no partial one under the cache.
fn assert_cache_empty(cache: &Path) {
    let root = cache.join("penumbra/dicomweb");
    let entries: Vec<_> = std::fs::read_dir(&root).into_iter().flatten().map(|e| e.unwrap().path()).collect();
    assert!(entries.is_empty(), "left in the cache: {entries:?}");
}

#[test]
fn orthanc_refusals_are_clear_errors() {
    let test = "orthanc_refusals_are_clear_errors";
    let Some(orthanc) = Orthanc::start(test) else { return };
    let (tmp, cache) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (ct, _) = two_studies(&orthanc, tmp.path(), test);
    let url = series_url(&orthanc, &ct.volume, cache.path());

    let (code, _, err) = penumbra(&["info", &url], cache.path(), Some((USER, "wrong-password")));
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("refused the credentials (HTTP 401)") && err.contains(&url), "{err}");
    assert!(!err.contains("wrong-password"), "the password is in the message: {err}");
    let (code, _, err) = penumbra(&["info", &url], cache.path(), None);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("asks for credentials") && err.contains("PENUMBRA_DICOMWEB_USER"), "{err}");
    let (code, _, err) =
        penumbra(&["pacs", "search", "--server", &orthanc.dicomweb()], cache.path(), Some((USER, "nope")));
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("refused the credentials"), "{err}");

    let unknown = format!("{url}9");
    let (code, _, err) = penumbra(&["info", &unknown], cache.path(), Some((USER, PASSWORD)));
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("lists no instances") && err.contains(&unknown), "{err}");

    let with_password = url.replacen("http://", &format!("http://{USER}:{PASSWORD}@"), 1);
    let (code, _, err) = penumbra(&["info", &with_password], cache.path(), None);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("credentials in the URL are refused") && !err.contains(PASSWORD), "{err}");
    assert_cache_empty(cache.path());
}

/// A loopback server answering each request with `answer(head)` (given
/// the request line and headers; a whole HTTP response, or `None`: accept
/// and never answer), one thread per connection.
fn fake_server(answer: impl Fn(&str) -> Option<Vec<u8>> + Send + Sync + 'static) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let answer = std::sync::Arc::new(answer);
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let (Ok(mut stream), answer) = (stream, answer.clone()) else { continue };
            std::thread::spawn(move || {
                let mut head = Vec::new();
                let mut byte = [0u8];
                while !head.ends_with(b"\r\n\r\n") && stream.read(&mut byte).is_ok_and(|n| n == 1) {
                    head.push(byte[0]);
                }
                match answer(&String::from_utf8_lossy(&head)) {
                    Some(bytes) => {
                        let _ = stream.write_all(&bytes);
                    }
                    None => std::thread::sleep(Duration::from_secs(30)),
                }
            });
        }
    });
    format!("http://127.0.0.1:{port}/dicom-web")
}

fn http(status: &str, content_type: &str, body: &[u8]) -> Vec<u8> {
    let mut out = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    )
    .into_bytes();
    out.extend_from_slice(body);
    out
}

const STUDY: &str = "1.2.826.0.1.3680043.10.1";
const SERIES: &str = "1.2.826.0.1.3680043.10.1.2";

/// QIDO answers for a series of `listed` instances announced as `announced`;
/// each instance answered by `instance`.
fn series_server(
    listed: usize,
    announced: usize,
    instance: impl Fn() -> Option<Vec<u8>> + Send + Sync + 'static,
) -> String {
    fake_server(move |head| {
        let path = head.split_whitespace().nth(1).unwrap_or("/");
        let json = "application/dicom+json";
        if path.ends_with(&format!("/series/{SERIES}/instances")) {
            let list: Vec<_> = (0..listed)
                .map(|i| serde_json::json!({ "00080018": { "vr": "UI", "Value": [format!("{SERIES}.{}", i + 1)] } }))
                .collect();
            Some(http("200 OK", json, serde_json::Value::from(list).to_string().as_bytes()))
        } else if path.contains(&format!("/studies/{STUDY}/series?SeriesInstanceUID={SERIES}")) {
            let answer = serde_json::json!([{
                "0020000E": { "vr": "UI", "Value": [SERIES] },
                "00201209": { "vr": "IS", "Value": [announced] },
            }]);
            Some(http("200 OK", json, answer.to_string().as_bytes()))
        } else if path.contains(&format!("/series/{SERIES}/instances/")) {
            instance()
        } else {
            Some(http("404 Not Found", "text/plain", b"no such resource"))
        }
    })
}

fn multipart(announced_boundary: &str, used_boundary: &str, body: &[u8], close: bool) -> Vec<u8> {
    let mut b = format!("--{used_boundary}\r\nContent-Type: application/dicom\r\n\r\n").into_bytes();
    b.extend_from_slice(body);
    if close {
        b.extend_from_slice(format!("\r\n--{used_boundary}--\r\n").as_bytes());
    }
    http("200 OK", &format!("multipart/related; type=\"application/dicom\"; boundary={announced_boundary}"), &b)
}

#[test]
fn bad_servers_get_clear_errors_and_leave_nothing_behind() {
    let series_path = format!("/studies/{STUDY}/series/{SERIES}");
    let dicom_like = {
        let mut d = vec![0u8; 128];
        d.extend_from_slice(b"DICM");
        d.extend_from_slice(&[0u8; 64]);
        d
    };
    let refused = format!("http://127.0.0.1:{}/dicom-web", free_port());
    let huge = {
        // No Content-Length: the ceiling is found while the body streams.
        let mut r =
            b"HTTP/1.1 200 OK\r\nContent-Type: multipart/related; boundary=B\r\nConnection: close\r\n\r\n".to_vec();
        r.extend(std::iter::repeat_n(b'x', 3 << 20));
        r
    };
    let d = dicom_like.clone();
    let cases: Vec<(&str, String, &[&str], &str)> = vec![
        ("connection refused", refused, &[], "connection refused"),
        ("a server that stalls", series_server(1, 1, || None), &[], ""),
        (
            "malformed JSON",
            fake_server(|_| Some(http("200 OK", "application/dicom+json", b"[{\"00080018\": {\"vr"))),
            &[],
            "not valid JSON",
        ),
        (
            "a wrong boundary",
            series_server(1, 1, move || Some(multipart("AAA", "BBB", &d, true))),
            &[],
            "not in the body",
        ),
        (
            "a truncated instance",
            series_server(1, 1, move || Some(multipart("B", "B", &dicom_like[..100], false))),
            &[],
            "cut short",
        ),
        (
            "an answer over the memory ceiling",
            series_server(1, 1, move || Some(huge.clone())),
            &["--max-memory", "1MiB"],
            "larger than the memory ceiling of 1.0 MiB",
        ),
        (
            "fewer instances than announced",
            series_server(2, 3, || None),
            &[],
            "announced 3 instances in this series but lists only 2",
        ),
        (
            "not a DICOM part",
            series_server(1, 1, || Some(multipart("B", "B", b"hello", true))),
            &[],
            "not a DICOM file",
        ),
        (
            "404",
            fake_server(|_| Some(http("404 Not Found", "text/plain", b""))),
            &[],
            "not found on the server (HTTP 404)",
        ),
    ];
    for (what, server, extra, expected) in cases {
        let cache = tempfile::tempdir().unwrap();
        let url = format!("{server}{series_path}");
        let mut args = vec!["info", url.as_str(), "--read-timeout-s", "1", "--connect-timeout-s", "2"];
        args.extend(extra);
        let start = Instant::now();
        let (code, _, err) = penumbra(&args, cache.path(), None);
        let expected = if expected.is_empty() { "stopped answering for 1 s (--read-timeout-s)" } else { expected };
        assert_eq!(code, Some(1), "{what}: not a clear error: {err}");
        assert!(err.contains(expected), "{what}: {err}");
        assert!(err.contains(&server), "{what}: the URL is not named: {err}");
        assert!(start.elapsed() < Duration::from_secs(30), "{what}: took {:?}", start.elapsed());
        assert_cache_empty(cache.path());
    }
}

#[test]
fn a_bearer_token_is_sent_as_the_authorization_header() {
    let server = fake_server(|head| {
        let authorised = head.lines().any(|l| l.eq_ignore_ascii_case("authorization: Bearer t0ken-abc"));
        Some(match authorised {
            true => http("200 OK", "application/dicom+json", b"[]"),
            false => http("401 Unauthorized", "text/plain", b""),
        })
    });
    let cache = tempfile::tempdir().unwrap();
    let search = |token: Option<&str>| {
        let mut cmd = common::penumbra();
        cmd.args(["pacs", "search", "--server", &server]).env("XDG_CACHE_HOME", cache.path());
        cmd.env_remove("PENUMBRA_DICOMWEB_USER").env_remove("PENUMBRA_DICOMWEB_PASSWORD");
        match token {
            Some(t) => cmd.env("PENUMBRA_DICOMWEB_TOKEN", t),
            None => cmd.env_remove("PENUMBRA_DICOMWEB_TOKEN"),
        };
        common::run_command(&mut cmd, LIMIT)
    };
    let (code, _, err) = search(Some("t0ken-abc"));
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("0 studies found"), "{err}");
    let (code, _, err) = search(Some("wrong-t0ken"));
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("refused the credentials") && !err.contains("wrong-t0ken"), "{err}");
    let (code, _, err) = search(None);
    assert!(code == Some(1) && err.contains("asks for credentials"), "{err}");
}

/// An https server on 127.0.0.1 with a fresh self-signed certificate,
/// answering every request with an empty QIDO answer.
fn self_signed_server() -> String {
    use rustls::pki_types::{PrivateKeyDer, PrivatePkcs8KeyDer};
    let certified = rcgen::generate_simple_self_signed(vec!["127.0.0.1".to_string()]).unwrap();
    let key = PrivateKeyDer::Pkcs8(PrivatePkcs8KeyDer::from(certified.signing_key.serialize_der()));
    #[allow(deprecated)] // ring's provider: aws-lc needs cmake (the build rule)
    let provider = std::sync::Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_no_client_auth()
        .with_single_cert(vec![certified.cert.der().clone()], key)
        .unwrap();
    let config = std::sync::Arc::new(config);
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    std::thread::spawn(move || {
        for stream in listener.incoming().flatten() {
            let config = config.clone();
            std::thread::spawn(move || {
                let connection = rustls::ServerConnection::new(config).unwrap();
                let mut tls = rustls::StreamOwned::new(connection, stream);
                let mut head = Vec::new();
                let mut byte = [0u8];
                while !head.ends_with(b"\r\n\r\n") && tls.read(&mut byte).is_ok_and(|n| n == 1) {
                    head.push(byte[0]);
                }
                let _ = tls.write_all(&http("200 OK", "application/dicom+json", b"[]"));
                let _ = tls.flush();
                tls.conn.send_close_notify();
                let _ = tls.flush();
            });
        }
    });
    format!("https://127.0.0.1:{port}/dicom-web")
}

#[test]
fn certificates_are_verified_unless_insecure_is_asked() {
    let server = self_signed_server();
    let cache = tempfile::tempdir().unwrap();
    let (code, _, err) = penumbra(&["pacs", "search", "--server", &server], cache.path(), None);
    assert_eq!(code, Some(1), "a self-signed certificate is accepted: {err}");
    assert!(err.contains("TLS failed") && err.contains("--insecure") && err.contains(&server), "{err}");
    let (code, _, err) = penumbra(&["pacs", "search", "--server", &server, "--insecure"], cache.path(), None);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("0 studies found"), "{err}");
}

/// A real CT (the shared data's Philips pancreas series, JPEG-LS lossless)
/// stored in Orthanc comes back over DICOMweb compressed as stored and
/// loads exactly as the files on disk.
#[test]
fn a_real_jpeg_ls_ct_over_dicomweb_is_the_ct_on_disk() {
    let test = "a_real_jpeg_ls_ct_over_dicomweb_is_the_ct_on_disk";
    let Some(data) = common::shared_data(test) else { return };
    let Some(orthanc) = Orthanc::start(test) else { return };
    let folder = data.join("ct_pancreas_philips/jpegls_lossless");
    let tmp = tempfile::tempdir().unwrap();
    // Only the DICOM files (the folder also holds notes).
    let files = tmp.path().join("ct");
    std::fs::create_dir(&files).unwrap();
    for entry in std::fs::read_dir(&folder).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "dcm") {
            std::fs::copy(&path, files.join(path.file_name().unwrap())).unwrap();
        }
    }
    orthanc.store(&files);
    let on_disk = io::load(&folder, &LoadOptions::default()).unwrap();
    let cache = tempfile::tempdir().unwrap();
    let url = series_url(&orthanc, &on_disk, cache.path());
    let options = LoadOptions { network: network(cache.path()), ..Default::default() };
    let remote = io::load(Path::new(&url), &options).unwrap();
    assert_same_volume(&remote, &on_disk, "the pancreas CT");
    assert_eq!(remote.warnings().len(), on_disk.warnings().len(), "{:?}", remote.warnings());
    // As stored: the cached files are JPEG-LS, not transcoded.
    let first = |dir: &Path| std::fs::read_dir(dir).unwrap().next().unwrap().unwrap().path();
    let study = first(&cache.path().join("penumbra/dicomweb"));
    let one = first(&first(&study));
    let meta = dicom_object::open_file(&one).unwrap();
    assert_eq!(meta.meta().transfer_syntax().trim_end_matches('\0'), "1.2.840.10008.1.2.4.80");
}
