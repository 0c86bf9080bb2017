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
}

impl HttpStore {
    pub fn new(root: &str, network: &crate::io::dicomweb::NetworkOptions, ceiling: u64) -> HttpStore {
        HttpStore {
            root: root.trim_end_matches('/').to_string(),
            client: Client::new(network),
            budget: Budget::new(ceiling),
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
            ByteRange::FromStart(offset, Some(length)) => format!("bytes={offset}-{}", offset + length - 1),
            ByteRange::FromStart(offset, None) => format!("bytes={offset}-"),
            ByteRange::Suffix(length) => format!("bytes=-{length}"),
        });
        let Some(response) = self.client.get_if_found(&url, "*/*", header.as_deref())? else { return Ok(None) };
        let partial = response.status().as_u16() == 206;
        let body = self.client.body(&url, response, &self.budget, &|| false)?;
        self.budget.release(body.len() as u64);
        match range {
            // The server sent the whole value: cut the range out here.
            Some(r) if !partial => {
                let size = body.len() as u64;
                if r.end(size) > size || r.start(size) > r.end(size) {
                    return Err(LoadError::remote(
                        &url,
                        format!("holds {size} bytes, fewer than the range {r:?} asks"),
                    ));
                }
                Ok(Some(body[r.to_range_usize(size)].to_vec()))
            }
            _ => Ok(Some(body)),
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
