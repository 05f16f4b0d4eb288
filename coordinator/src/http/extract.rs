//! Path parameters parsed and validated once, in the extractor: a handler
//! receives a valid id or the request is a 400.

use std::str::FromStr;

use axum::extract::{FromRequestParts, Path};
use axum::http::request::Parts;

use super::error::ApiError;

/// A path parameter of type `T`, parsed with its `FromStr` (the id types
/// validate there).
pub struct Id<T>(pub T);

impl<S, T> FromRequestParts<S> for Id<T>
where
    S: Send + Sync,
    T: FromStr,
    T::Err: std::fmt::Display,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        let Path(raw) = Path::<String>::from_request_parts(parts, state).await.map_err(|e| ApiError::bad_request(e.body_text()))?;
        raw.parse::<T>().map(Id).map_err(|e| ApiError::bad_request(e.to_string()))
    }
}
