//! HTTP for DICOMweb and OME-Zarr stores: ureq over rustls with the `ring`
//! provider and Mozilla's roots, the configured timeouts, credentials as a
//! header, and every failure turned into a sentence that names the URL
//! (never the credentials).

use super::dicomweb::{self, Credentials, NetworkOptions};
use crate::io::LoadError;
use std::io::Read;
use std::sync::Arc;

pub type Response = ureq::http::Response<ureq::Body>;

pub struct Client {
    agent: ureq::Agent,
    authorization: Option<String>,
    options: NetworkOptions,
}

impl Client {
    pub fn new(options: &NetworkOptions) -> Client {
        // Deprecated for lacking post-quantum key exchange, which only
        // aws-lc-rs has; aws-lc needs cmake, which the build rule excludes.
        #[allow(deprecated)]
        let provider = Arc::new(rustls::crypto::ring::default_provider());
        let tls = ureq::tls::TlsConfig::builder()
            .provider(ureq::tls::TlsProvider::Rustls)
            .unversioned_rustls_crypto_provider(provider)
            .root_certs(ureq::tls::RootCerts::WebPki)
            .disable_verification(options.insecure)
            .build();
        let config = ureq::Agent::config_builder()
            .tls_config(tls)
            .http_status_as_error(false)
            .timeout_connect(Some(options.connect_timeout))
            .timeout_resolve(Some(options.connect_timeout))
            .timeout_recv_response(Some(options.read_timeout))
            .timeout_per_read(Some(options.read_timeout))
            // Credentials follow a redirect on the same host (http → https).
            .redirect_auth_headers(ureq::config::RedirectAuthHeaders::SameHost)
            .user_agent(concat!("penumbra/", env!("CARGO_PKG_VERSION")))
            .build();
        let authorization = match &options.credentials {
            Credentials::None => None,
            Credentials::Basic { user, password } => Some(format!("Basic {}", base64(format!("{user}:{password}")))),
            Credentials::Bearer(token) => Some(format!("Bearer {token}")),
        };
        Client { agent: config.new_agent(), authorization, options: options.clone() }
    }

    /// GET `url` asking for `accept`; a status other than 2xx is an error
    /// saying what it means here.
    pub fn get(&self, url: &str, accept: &str) -> Result<Response, LoadError> {
        self.get_if_found(url, accept, None)?
            .ok_or_else(|| LoadError::remote(url, "not found on the server (HTTP 404)"))
    }

    /// [`Client::get`] with `None` for HTTP 404 (a key a store does not
    /// hold) and `range` (`bytes=…`) sent as a Range header: a 206 answer
    /// holds that range, a 200 the whole value (servers may ignore it).
    pub fn get_if_found(&self, url: &str, accept: &str, range: Option<&str>) -> Result<Option<Response>, LoadError> {
        let mut request = self.agent.get(url).header("Accept", accept);
        if let Some(range) = range {
            request = request.header("Range", range);
        }
        // Credentials given for one server go to that server only.
        let ours = self.options.credentials_for.as_ref().is_none_or(|o| dicomweb::origin(url).as_ref() == Some(o));
        let authorization = self.authorization.as_ref().filter(|_| ours);
        if let Some(a) = authorization {
            request = request.header("Authorization", a);
        }
        let response = request.call().map_err(|e| self.failure(url, &e))?;
        let status = response.status().as_u16();
        if (200..300).contains(&status) {
            return Ok(Some(response));
        }
        if status == 404 {
            return Ok(None);
        }
        let reason = match status {
            401 | 403 if authorization.is_some() => format!(
                "the server refused the credentials (HTTP {status}): check {} and {}, or {}",
                dicomweb::USER_VAR,
                dicomweb::PASSWORD_VAR,
                dicomweb::TOKEN_VAR
            ),
            401 | 403 => format!(
                "the server asks for credentials (HTTP {status}): set {} and {}, or {}",
                dicomweb::USER_VAR,
                dicomweb::PASSWORD_VAR,
                dicomweb::TOKEN_VAR
            ),
            _ => format!("the server answered HTTP {status} {}", response.status().canonical_reason().unwrap_or("")),
        };
        Err(LoadError::remote(url, reason.trim_end()))
    }

    /// The whole body of `response`, each chunk taken from `budget` as it
    /// arrives (the caller gives the body's bytes back once it has written
    /// them; a failed read gives back what it took); abandoned as cancelled
    /// once `stop` says so.
    pub fn body(
        &self,
        url: &str,
        response: Response,
        budget: &Budget,
        stop: &dyn Fn() -> bool,
    ) -> Result<Vec<u8>, LoadError> {
        if let Some(n) = response.body().content_length() {
            budget.check(url, n)?;
        }
        let mut out = Vec::new();
        let result = self.read_into(url, response, budget, stop, &mut out);
        if result.is_err() {
            budget.release(out.len() as u64);
        }
        result.map(|()| out)
    }

    fn read_into(
        &self,
        url: &str,
        response: Response,
        budget: &Budget,
        stop: &dyn Fn() -> bool,
        out: &mut Vec<u8>,
    ) -> Result<(), LoadError> {
        let mut reader = response.into_body().into_reader();
        let mut chunk = vec![0u8; 1 << 20];
        loop {
            if stop() {
                return Err(LoadError::Cancelled { path: url.into() });
            }
            let n = reader.read(&mut chunk).map_err(|e| self.read_failure(url, e))?;
            if n == 0 {
                return Ok(());
            }
            // Taken before it is kept, so a refusal gives back exactly `out`.
            if !budget.take(n as u64) {
                budget.release(n as u64);
                return Err(budget.too_large(url));
            }
            out.extend_from_slice(&chunk[..n]);
        }
    }

    fn read_failure(&self, url: &str, e: std::io::Error) -> LoadError {
        if e.kind() == std::io::ErrorKind::TimedOut {
            return self.failure(url, &ureq::Error::Timeout(ureq::Timeout::PerRead));
        }
        match e.into_inner().map(|inner| inner.downcast::<ureq::Error>()) {
            Some(Ok(inner)) => self.failure(url, &inner),
            Some(Err(other)) => LoadError::remote(url, format!("reading the answer failed: {other}")),
            None => LoadError::remote(url, "reading the answer failed"),
        }
    }

    fn failure(&self, url: &str, e: &ureq::Error) -> LoadError {
        use ureq::Timeout;
        let (connect, read) = (self.options.connect_timeout.as_secs_f64(), self.options.read_timeout.as_secs_f64());
        let reason = match e {
            ureq::Error::Timeout(Timeout::Connect | Timeout::Resolve) => {
                format!("could not connect within {connect} s (--connect-timeout-s)")
            }
            ureq::Error::Timeout(_) => format!("the server stopped answering for {read} s (--read-timeout-s)"),
            ureq::Error::HostNotFound => "the host name is not known (DNS)".to_string(),
            ureq::Error::Io(io) if io.kind() == std::io::ErrorKind::ConnectionRefused => {
                "connection refused: no server listens at this address and port".to_string()
            }
            ureq::Error::Io(io) if io.kind() == std::io::ErrorKind::TimedOut => {
                format!("the server stopped answering for {read} s (--read-timeout-s)")
            }
            ureq::Error::Io(io) if io.get_ref().is_some_and(|e| e.is::<rustls::Error>()) => format!(
                "TLS failed: {io} (is it an https server? If its certificate is self-signed and you trust it, pass --insecure)"
            ),
            // The system resolver's words (std has no error kind for it).
            ureq::Error::Io(io) if io.to_string().contains("failed to lookup address") => {
                "the host name is not known (DNS)".to_string()
            }
            ureq::Error::ConnectionFailed => "could not connect to the server".to_string(),
            ureq::Error::Rustls(_) | ureq::Error::Tls(_) => format!(
                "TLS failed: {e} (if the server's certificate is self-signed and you trust it, pass --insecure)"
            ),
            other => crate::io::error_chain(other),
        };
        LoadError::remote(url, reason)
    }
}

/// Memory that answers may hold at once: the load's ceiling, shared by
/// the downloads in flight (each gives back what it took once written).
pub struct Budget {
    ceiling: u64,
    held: std::sync::atomic::AtomicU64,
}

impl Budget {
    pub fn new(ceiling: u64) -> Budget {
        Budget { ceiling, held: std::sync::atomic::AtomicU64::new(0) }
    }

    fn too_large(&self, url: &str) -> LoadError {
        LoadError::remote(
            url,
            format!(
                "the answer is larger than the memory ceiling of {} (--max-memory or PENUMBRA_MAX_MEMORY raise it)",
                crate::io::human_bytes(self.ceiling)
            ),
        )
    }

    /// Whether `bytes` more could fit beside what is held.
    fn check(&self, url: &str, bytes: u64) -> Result<(), LoadError> {
        let held = self.held.load(std::sync::atomic::Ordering::Relaxed);
        if held.saturating_add(bytes) > self.ceiling { Err(self.too_large(url)) } else { Ok(()) }
    }

    /// Takes `bytes`; false (still taken) when that passes the ceiling.
    fn take(&self, bytes: u64) -> bool {
        self.held.fetch_add(bytes, std::sync::atomic::Ordering::Relaxed).saturating_add(bytes) <= self.ceiling
    }

    /// Gives back `bytes` taken before.
    pub fn release(&self, bytes: u64) {
        self.held.fetch_sub(bytes, std::sync::atomic::Ordering::Relaxed);
    }
}

/// RFC 4648 base64 with padding (HTTP basic credentials).
fn base64(text: String) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let bytes = text.as_bytes();
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let n = (u32::from(chunk[0]) << 16)
            | (u32::from(*chunk.get(1).unwrap_or(&0)) << 8)
            | u32::from(*chunk.get(2).unwrap_or(&0));
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            let c = ALPHABET[(n >> shift) as usize & 63] as char;
            out.push(if i <= chunk.len() { c } else { '=' });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_as_rfc_4648_says() {
        for (text, encoded) in
            [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foob", "Zm9vYg=="), ("fooba", "Zm9vYmE=")]
        {
            assert_eq!(super::base64(text.to_string()), encoded);
        }
        assert_eq!(super::base64("penumbra:secret".to_string()), "cGVudW1icmE6c2VjcmV0");
    }
}
