//! A read-only Zarr store over HTTP(S): any static file server or object
//! store that serves the store's files under one URL. Keys are fetched with
//! penumbra's own client (rustls with `ring`, the network options'
//! timeouts and credentials), byte ranges with a Range header (the shard
//! indexes and inner chunks of sharded arrays), a 404 taken as a key the
//! store does not hold (a chunk of fill values).

use crate::io::LoadError;
use crate::io::http::{Budget, Client};
use zarrs::storage::byte_range::{ByteRange, ByteRangeIterator};
use zarrs::storage::{Bytes, MaybeBytes, MaybeBytesIterator, ReadableStorageTraits, StorageError, StoreKey};

pub struct HttpStore {
    /// The store's root, without a trailing slash.
    root: String,
    client: Client,
    /// What one answer may hold: the load's memory ceiling.
    budget: Budget,
    /// Whole values a server sent when asked for a range (it ignores
    /// Range, as Python's http.server does), newest last: the next ranges
    /// of the same key (a shard's index, then its inner chunks) are cut
    /// from them instead of fetching it whole again.
    whole: std::sync::Mutex<std::collections::VecDeque<(String, std::sync::Arc<Vec<u8>>)>>,
    /// One lock per key asked for by range: two ranges of one value in
    /// parallel wait for one answer rather than both fetching it whole.
    fetching: std::sync::Mutex<std::collections::HashMap<String, std::sync::Arc<std::sync::Mutex<()>>>>,
    /// Set once the server answered a range with 206: ranges then go in
    /// parallel, each fetching its own bytes.
    honours_ranges: std::sync::atomic::AtomicBool,
}

/// The most bytes of whole values [`HttpStore`] keeps.
const WHOLE_VALUES_BYTES: usize = 256 << 20;

impl HttpStore {
    pub fn new(root: &str, network: &crate::io::dicomweb::NetworkOptions, ceiling: u64) -> HttpStore {
        HttpStore {
            root: root.trim_end_matches('/').to_string(),
            client: Client::new(network),
            budget: Budget::new(ceiling),
            whole: Default::default(),
            fetching: Default::default(),
            honours_ranges: Default::default(),
        }
    }

    fn url(&self, key: &StoreKey) -> String {
        format!("{}/{}", self.root, key.as_str())
    }

    /// The value at `key` (or the bytes `range` asks for), `None` where
    /// the server has none.
    fn fetch(&self, key: &StoreKey, range: Option<&ByteRange>) -> Result<Option<Vec<u8>>, LoadError> {
        let url = self.url(key);
        if let Some(ByteRange::FromStart(_, Some(0)) | ByteRange::Suffix(0)) = range {
            return Ok(Some(Vec::new()));
        }
        let header = range.map(|r| match r {
            ByteRange::FromStart(offset, Some(length)) => {
                format!("bytes={offset}-{}", offset.saturating_add(length - 1))
            }
            ByteRange::FromStart(offset, None) => format!("bytes={offset}-"),
            ByteRange::Suffix(length) => format!("bytes=-{length}"),
        });
        let honoured = self.honours_ranges.load(std::sync::atomic::Ordering::Relaxed);
        let key_lock = range.filter(|_| !honoured).map(|_| {
            let mut locks = self.fetching.lock().unwrap_or_else(|e| e.into_inner());
            locks.entry(url.clone()).or_default().clone()
        });
        let _one_at_a_time = key_lock.as_ref().map(|l| l.lock().unwrap_or_else(|e| e.into_inner()));
        let kept = self
            .whole
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .find(|(k, _)| *k == url)
            .map(|(_, v)| v.clone());
        let whole = match kept {
            Some(whole) => whole,
            None => {
                let Some(response) = self.client.get_if_found(&url, "*/*", header.as_deref())? else { return Ok(None) };
                let partial = response.status().as_u16() == 206;
                if partial {
                    self.honours_ranges.store(true, std::sync::atomic::Ordering::Relaxed);
                }
                let body = self.client.body(&url, response, &self.budget, &|| false)?;
                self.budget.release(body.len() as u64);
                if partial || range.is_none() {
                    return Ok(Some(body));
                }
                let body = std::sync::Arc::new(body);
                self.keep(&url, body.clone());
                body
            }
        };
        // The whole value: the range cut out here.
        let Some(r) = range else { return Ok(Some(whole.to_vec())) };
        let size = whole.len() as u64;
        let fits = match *r {
            ByteRange::FromStart(offset, length) => {
                offset.checked_add(length.unwrap_or(0)).is_some_and(|end| end <= size)
            }
            ByteRange::Suffix(length) => length <= size,
        };
        if !fits {
            return Err(LoadError::remote(&url, format!("holds {size} bytes, fewer than the range {r:?} asks")));
        }
        Ok(Some(whole[r.to_range_usize(size)].to_vec()))
    }

    /// Keeps a whole value, dropping the oldest beyond [`WHOLE_VALUES_BYTES`].
    fn keep(&self, url: &str, value: std::sync::Arc<Vec<u8>>) {
        let mut whole = self.whole.lock().unwrap_or_else(|e| e.into_inner());
        whole.push_back((url.to_string(), value));
        while whole.iter().map(|(_, v)| v.len()).sum::<usize>() > WHOLE_VALUES_BYTES && whole.len() > 1 {
            whole.pop_front();
        }
    }
}

fn storage_error(e: LoadError) -> StorageError {
    StorageError::Other(e.to_string())
}

impl ReadableStorageTraits for HttpStore {
    fn get(&self, key: &StoreKey) -> Result<MaybeBytes, StorageError> {
        Ok(self.fetch(key, None).map_err(storage_error)?.map(Bytes::from))
    }

    fn get_partial_many<'a>(
        &'a self,
        key: &StoreKey,
        byte_ranges: ByteRangeIterator<'a>,
    ) -> Result<MaybeBytesIterator<'a>, StorageError> {
        let mut parts = Vec::new();
        for range in byte_ranges {
            match self.fetch(key, Some(&range)).map_err(storage_error)? {
                Some(bytes) => parts.push(Ok(Bytes::from(bytes))),
                None => return Ok(None),
            }
        }
        Ok(Some(Box::new(parts.into_iter())))
    }

    fn size_key(&self, key: &StoreKey) -> Result<Option<u64>, StorageError> {
        Ok(self.fetch(key, None).map_err(storage_error)?.map(|b| b.len() as u64))
    }

    fn supports_get_partial(&self) -> bool {
        true
    }
}
