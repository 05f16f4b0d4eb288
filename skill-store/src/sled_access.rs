//! [`AccessStorage`] on sled: trees `credentials`, `tokens` and `audit`
//! (keys: the entry's seq, big endian).

use protocol::{AccessName, AuditEntry, AuditPage, CredentialRecord};

use crate::access::{credential_key, AccessStorage, StoredToken, MAX_AUDIT_ENTRIES};
use crate::sled_store::{encode, SledStorage};
use crate::Result;

impl AccessStorage for SledStorage {
    fn put_credential(&self, record: &CredentialRecord) -> Result<()> {
        protocol::Validate::validate(record)?;
        self.commit(&self.tree("credentials")?, &[(credential_key(record), Some(encode(record)))])
    }

    fn credentials(&self) -> Result<Vec<CredentialRecord>> {
        let tree = self.tree("credentials")?;
        self.decode_all("credentials", tree.iter())
    }

    fn put_token(&self, token: &StoredToken) -> Result<()> {
        protocol::Validate::validate(token)?;
        self.commit(&self.tree("tokens")?, &[(token.info.name.as_str().as_bytes().to_vec(), Some(encode(token)))])
    }

    fn delete_token(&self, name: &AccessName) -> Result<bool> {
        let tree = self.tree("tokens")?;
        let key = name.as_str().as_bytes().to_vec();
        let existed = tree.contains_key(&key)?;
        if existed {
            self.commit(&tree, &[(key, None)])?;
        }
        Ok(existed)
    }

    fn tokens(&self) -> Result<Vec<StoredToken>> {
        let tree = self.tree("tokens")?;
        self.decode_all("tokens", tree.iter())
    }

    fn append_audit(&self, mut entry: AuditEntry) -> Result<u64> {
        let tree = self.tree("audit")?;
        let seq = tree.last()?.map_or(1, |(k, _)| u64::from_be_bytes(k.as_ref().try_into().unwrap_or([0; 8])) + 1);
        entry.seq = seq;
        let mut changes = vec![(seq.to_be_bytes().to_vec(), Some(encode(&entry)))];
        if seq > MAX_AUDIT_ENTRIES {
            changes.push(((seq - MAX_AUDIT_ENTRIES).to_be_bytes().to_vec(), None));
        }
        self.commit(&tree, &changes)?;
        Ok(seq)
    }

    fn audit(&self, offset: u64, limit: u32) -> Result<AuditPage> {
        let tree = self.tree("audit")?;
        let entries = tree
            .iter()
            .rev()
            .skip(offset as usize)
            .take(limit as usize)
            .filter_map(|item| item.ok())
            .filter_map(|(k, v)| self.decode::<AuditEntry>("audit", &k, &v).ok())
            .collect();
        Ok(AuditPage { total: tree.len() as u64, entries })
    }
}
