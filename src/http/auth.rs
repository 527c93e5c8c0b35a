//! Optional API-key authentication of the `/plans` routes (`--api-keys-file`).
//!
//! The keys file holds the SHA-256 of each key, never a key. A request's bearer key is
//! hashed and compared with every stored hash in constant time, without stopping at a
//! match, so the answer time says nothing about which bytes of a key were right. Keys
//! and the `Authorization` header are never logged: the request span records only the
//! method and the path, and the header is removed before the request goes on.

use std::path::Path;
use std::sync::Arc;

use anyhow::Context;
use axum::extract::{Request, State};
use axum::http::{header, HeaderMap};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use base64::Engine;
use sha2::{Digest, Sha256};
use subtle::{Choice, ConstantTimeEq};
use utoipa::openapi::schema::{ObjectBuilder, Type};
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityRequirement, SecurityScheme};
use utoipa::openapi::{Content, Header, OpenApi, Ref, RefOr, ResponseBuilder};

use super::error::{ApiError, PROBLEM_JSON};

/// Name of the bearer security scheme in the OpenAPI document.
pub const SCHEME: &str = "bearer";
/// Fewest characters `amr-planner hash-key` accepts in a key.
pub const MIN_KEY_CHARS: usize = 16;

/// The accepted keys, as SHA-256 digests.
#[derive(Debug, Clone)]
pub struct ApiKeys {
    digests: Vec<[u8; 32]>,
}

/// Why a keys file was refused; the service does not start.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum KeysFileError {
    /// A line that is neither blank, a comment, nor 64 hex digits. The line itself is
    /// not quoted: it might be a key pasted by mistake.
    #[error(
        "line {line}: expected the 64 hex digits of a key's SHA-256 \
         (`amr-planner hash-key` makes one), got {found}"
    )]
    Malformed {
        /// 1-based line number.
        line: usize,
        /// What the line holds instead, without its content.
        found: String,
    },
    /// No key at all: every request would be refused.
    #[error("no API key in the file (every /plans request would be refused); add one or unset the option")]
    Empty,
}

impl ApiKeys {
    /// Parses a keys file: one hex SHA-256 a line; blank lines and `#` comments (whole
    /// lines, or after a digest) are ignored.
    pub fn parse(text: &str) -> Result<ApiKeys, KeysFileError> {
        let mut digests = Vec::new();
        for (index, raw) in text.lines().enumerate() {
            let line = raw.split('#').next().unwrap_or_default().trim();
            if line.is_empty() {
                continue;
            }
            let malformed = |found: String| KeysFileError::Malformed {
                line: index + 1,
                found,
            };
            let chars = line.chars().count();
            if chars != 64 {
                return Err(malformed(format!("{chars} characters")));
            }
            let mut digest = [0u8; 32];
            hex::decode_to_slice(line, &mut digest)
                .map_err(|_| malformed("a character that is not a hex digit".into()))?;
            digests.push(digest);
        }
        if digests.is_empty() {
            return Err(KeysFileError::Empty);
        }
        Ok(ApiKeys { digests })
    }

    /// Reads and parses the keys file at `path`.
    pub fn load(path: &Path) -> anyhow::Result<ApiKeys> {
        let context = || format!("API keys file {}", path.display());
        let text = std::fs::read_to_string(path).with_context(context)?;
        ApiKeys::parse(&text).with_context(context)
    }

    /// Number of keys.
    pub fn len(&self) -> usize {
        self.digests.len()
    }

    /// Never true: a file without keys is refused.
    pub fn is_empty(&self) -> bool {
        self.digests.is_empty()
    }

    /// True when `key` hashes to one of the stored digests. Every digest is compared,
    /// each in constant time, whether or not an earlier one matched.
    pub fn accepts(&self, key: &str) -> bool {
        let presented: [u8; 32] = Sha256::digest(key.as_bytes()).into();
        let mut found = Choice::from(0);
        for digest in &self.digests {
            found |= digest.ct_eq(&presented);
        }
        found.into()
    }
}

/// The line of a keys file for `key`: its SHA-256 in lower-case hex. The key must be
/// an RFC 6750 `b64token` (letters, digits, `-._~+/`, then optional `=`), so that it
/// fits in an `Authorization: Bearer` header, of at least [`MIN_KEY_CHARS`] characters.
pub fn hash_key(key: &str) -> Result<String, String> {
    let body = key.trim_end_matches('=');
    let is_token_char = |c: char| c.is_ascii_alphanumeric() || "-._~+/".contains(c);
    if body.is_empty() || !body.chars().all(is_token_char) {
        return Err(
            "a key may hold only letters, digits and -._~+/ (and = at the end), so that it \
             can be sent as Authorization: Bearer KEY"
                .into(),
        );
    }
    if key.chars().count() < MIN_KEY_CHARS {
        return Err(format!(
            "a key needs at least {MIN_KEY_CHARS} characters (`openssl rand -hex 32` makes a good one)"
        ));
    }
    Ok(hex::encode(Sha256::digest(key.as_bytes())))
}

/// The key of an `Authorization: Bearer KEY` header (scheme case-insensitive).
fn bearer_key(headers: &HeaderMap) -> Option<&str> {
    let value = headers.get(header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, key) = value.trim().split_once(' ')?;
    let key = key.trim();
    (scheme.eq_ignore_ascii_case("bearer") && !key.is_empty()).then_some(key)
}

/// The key a page request (`/ui`) presents: the password of an `Authorization: Basic`
/// header (the user name is ignored), which is how a browser asks a person for it, or a
/// bearer key as on the API.
pub fn page_key(headers: &HeaderMap) -> Option<String> {
    if let Some(key) = bearer_key(headers) {
        return Some(key.to_string());
    }
    let value = headers.get(header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, credentials) = value.trim().split_once(' ')?;
    if !scheme.eq_ignore_ascii_case("basic") {
        return None;
    }
    let decoded = base64::engine::general_purpose::STANDARD
        .decode(credentials.trim())
        .ok()?;
    let decoded = String::from_utf8(decoded).ok()?;
    let (_user, password) = decoded.split_once(':')?;
    (!password.is_empty()).then(|| password.to_string())
}

/// Middleware of the `/plans` routes when keys are configured: 401 with a
/// `WWW-Authenticate: Bearer` challenge unless the request carries a valid key.
pub async fn require_api_key(
    State(keys): State<Arc<ApiKeys>>,
    mut request: Request,
    next: Next,
) -> Response {
    let verdict = bearer_key(request.headers()).map(|key| keys.accepts(key));
    match verdict {
        Some(true) => {
            request.headers_mut().remove(header::AUTHORIZATION);
            next.run(request).await
        }
        Some(false) => ApiError::Unauthorized { invalid_key: true }.into_response(),
        None => ApiError::Unauthorized { invalid_key: false }.into_response(),
    }
}

/// Documents the keys in `openapi`: the `bearer` HTTP scheme, and on every `/plans`
/// operation a bearer requirement and the 401 answer. The requirement is optional
/// (`security: [{}, {"bearer": []}]`): the same document serves a server with keys
/// and one without.
pub fn document(openapi: &mut OpenApi) {
    let mut scheme = Http::new(HttpAuthScheme::Bearer);
    scheme.description = Some(
        "An API key, required on every /plans and /fleet-plans route when the server \
         runs with --api-keys-file; without it, no authentication."
            .into(),
    );
    openapi
        .components
        .get_or_insert_with(Default::default)
        .add_security_scheme(SCHEME, SecurityScheme::Http(scheme));
    let mut challenge = Header::new(ObjectBuilder::new().schema_type(Type::String));
    challenge.description =
        Some("`Bearer`, or `Bearer error=\"invalid_token\"` for a wrong key".into());
    let unauthorized = ResponseBuilder::new()
        .description("API keys are configured and the request has none, or a wrong one")
        .content(
            PROBLEM_JSON,
            Content::new(Some(Ref::from_schema_name("Problem"))),
        )
        .header("WWW-Authenticate", challenge)
        .build();
    let plans = openapi.paths.paths.iter_mut().filter(|(path, _)| {
        ["/plans", "/fleet-plans", "/robots", "/vda5050", "/shifts"]
            .iter()
            .any(|root| *path == root || path.starts_with(&format!("{root}/")))
    });
    for (_, item) in plans {
        let operations = [
            &mut item.get,
            &mut item.put,
            &mut item.post,
            &mut item.delete,
            &mut item.options,
            &mut item.head,
            &mut item.patch,
            &mut item.trace,
        ];
        for operation in operations.into_iter().flatten() {
            operation.security = Some(vec![
                SecurityRequirement::default(),
                SecurityRequirement::new(SCHEME, Vec::<String>::new()),
            ]);
            operation
                .responses
                .responses
                .insert("401".into(), RefOr::T(unauthorized.clone()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    const KEY: &str = "0123456789abcdef-key";

    #[test]
    fn a_hashed_key_is_accepted_and_others_are_not() {
        let line = hash_key(KEY).unwrap();
        let other = hash_key("another-key-of-16+chars").unwrap();
        let keys = ApiKeys::parse(&format!(
            "# keys of the WMS\n\n{other}\n  {}  # prod\n",
            line.to_uppercase()
        ))
        .unwrap();
        assert_eq!(keys.len(), 2);
        assert!(keys.accepts(KEY));
        assert!(keys.accepts("another-key-of-16+chars"));
        assert!(!keys.accepts("0123456789abcdef-kez"));
        assert!(!keys.accepts(&line), "the digest itself is not a key");
        assert!(!keys.accepts(""));
    }

    #[test]
    fn malformed_files_name_the_line_and_not_its_content() {
        let digest = hash_key(KEY).unwrap();
        let err = ApiKeys::parse(&format!("# c\n{digest}\n{KEY}\n")).unwrap_err();
        assert_eq!(
            err,
            KeysFileError::Malformed {
                line: 3,
                found: "20 characters".into()
            }
        );
        assert!(!err.to_string().contains(KEY));
        let not_hex = format!("{}g", digest.get(..63).unwrap());
        assert!(matches!(
            ApiKeys::parse(&not_hex),
            Err(KeysFileError::Malformed { line: 1, .. })
        ));
        assert_eq!(
            ApiKeys::parse("# only comments\n\n").unwrap_err(),
            KeysFileError::Empty
        );
    }

    #[test]
    fn keys_must_fit_a_bearer_header_and_be_long_enough() {
        assert_eq!(
            hash_key("abc").unwrap_err(),
            format!(
                "a key needs at least {MIN_KEY_CHARS} characters (`openssl rand -hex 32` makes a good one)"
            )
        );
        assert!(hash_key("a key with spaces in it").is_err());
        assert!(hash_key("====================").is_err());
        assert!(hash_key("base64+/token-value==").is_ok());
    }

    #[test]
    fn bearer_header_parsing() {
        let key = |v: &'static str| {
            let mut h = HeaderMap::new();
            h.insert(header::AUTHORIZATION, HeaderValue::from_static(v));
            bearer_key(&h).map(str::to_string)
        };
        assert_eq!(key("Bearer abc").as_deref(), Some("abc"));
        assert_eq!(key("bearer   abc ").as_deref(), Some("abc"));
        assert_eq!(key("Basic abc"), None);
        assert_eq!(key("Bearer "), None);
        assert_eq!(bearer_key(&HeaderMap::new()), None);
    }

    #[test]
    fn page_key_is_the_basic_password_or_a_bearer_key() {
        let key = |v: &str| {
            let mut h = HeaderMap::new();
            h.insert(header::AUTHORIZATION, HeaderValue::from_str(v).unwrap());
            page_key(&h)
        };
        // base64("planner:s3cret:with:colons") and base64(":k") and base64("user:")
        assert_eq!(
            key("Basic cGxhbm5lcjpzM2NyZXQ6d2l0aDpjb2xvbnM=").as_deref(),
            Some("s3cret:with:colons")
        );
        assert_eq!(key("basic Oms=").as_deref(), Some("k"));
        assert_eq!(key("Basic dXNlcjo="), None);
        assert_eq!(key("Basic not base64!"), None);
        assert_eq!(key("Bearer abc").as_deref(), Some("abc"));
        assert_eq!(page_key(&HeaderMap::new()), None);
    }
}
