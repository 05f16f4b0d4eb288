//! API tokens: random 256-bit bearer secrets, shown once when issued and
//! stored only as their SHA-256; each carries a role. The book keeps the
//! stored hashes in memory for the HTTP layer and writes every change
//! through to the storage.

use std::collections::HashMap;
use std::sync::{Arc, RwLock};

use base64::Engine;
use protocol::{AccessName, IssuedToken, Role, TimestampMs, TokenInfo};
use rand::RngCore;
use sha2::{Digest, Sha256};
use skill_store::{Storage, StorageError, StoredToken};

/// The prefix of every token, so a leaked one is recognizable.
pub const TOKEN_PREFIX: &str = "sft_";

/// The hex SHA-256 of a token.
pub fn token_hash(token: &str) -> String {
    Sha256::digest(token.as_bytes()).iter().map(|b| format!("{b:02x}")).collect()
}

/// The tokens that are valid now.
pub struct TokenBook {
    storage: Arc<dyn Storage>,
    by_hash: RwLock<HashMap<String, TokenInfo>>,
}

impl TokenBook {
    /// The book of the tokens in `storage`.
    pub fn load(storage: Arc<dyn Storage>) -> Result<Self, StorageError> {
        let by_hash = storage.tokens()?.into_iter().map(|t| (t.sha256, t.info)).collect();
        Ok(TokenBook { storage, by_hash: RwLock::new(by_hash) })
    }

    fn map(&self) -> std::sync::RwLockWriteGuard<'_, HashMap<String, TokenInfo>> {
        self.by_hash.write().unwrap_or_else(|p| p.into_inner())
    }

    /// Issues a new token named `name` (replacing one of that name).
    pub fn issue(&self, name: AccessName, role: Role, now: TimestampMs) -> Result<IssuedToken, StorageError> {
        let mut secret = [0u8; 32];
        rand::rng().fill_bytes(&mut secret);
        let token = format!("{TOKEN_PREFIX}{}", base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(secret));
        let info = TokenInfo { name, role, issued_ms: now };
        let stored = StoredToken { info: info.clone(), sha256: token_hash(&token) };
        self.storage.put_token(&stored)?;
        let mut map = self.map();
        map.retain(|_, t| t.name != info.name);
        map.insert(stored.sha256, info.clone());
        Ok(IssuedToken { info, token })
    }

    /// Revokes the token named `name`; whether there was one.
    pub fn revoke(&self, name: &AccessName) -> Result<bool, StorageError> {
        let existed = self.storage.delete_token(name)?;
        self.map().retain(|_, t| &t.name != name);
        Ok(existed)
    }

    /// What `token` may do, if it is valid.
    pub fn verify(&self, token: &str) -> Option<TokenInfo> {
        if !token.starts_with(TOKEN_PREFIX) || token.len() > 128 {
            return None;
        }
        self.by_hash.read().unwrap_or_else(|p| p.into_inner()).get(&token_hash(token)).cloned()
    }

    pub fn list(&self) -> Vec<TokenInfo> {
        let mut list: Vec<TokenInfo> = self.by_hash.read().unwrap_or_else(|p| p.into_inner()).values().cloned().collect();
        list.sort_by(|a, b| a.name.cmp(&b.name));
        list
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skill_store::MemoryStorage;

    #[test]
    fn tokens_verify_until_revoked_and_only_their_hash_is_stored() {
        let storage: Arc<dyn Storage> = Arc::new(MemoryStorage::new());
        let book = TokenBook::load(storage.clone()).unwrap();
        let name = AccessName::new("night-shift").unwrap();
        let issued = book.issue(name.clone(), Role::Operator, 5).unwrap();
        assert_eq!(book.verify(&issued.token).map(|t| t.role), Some(Role::Operator));
        assert!(book.verify("sft_guess").is_none() && book.verify(&issued.token.replace("sft_", "xyz_")).is_none());
        let stored = storage.tokens().unwrap();
        assert_eq!(stored.len(), 1);
        assert!(stored[0].sha256 != issued.token && !format!("{stored:?}").contains(&issued.token[4..]));
        // A restarted coordinator knows it from the storage.
        assert!(TokenBook::load(storage.clone()).unwrap().verify(&issued.token).is_some());
        assert!(book.revoke(&name).unwrap());
        assert!(book.verify(&issued.token).is_none());
        assert!(TokenBook::load(storage).unwrap().verify(&issued.token).is_none());
    }
}
