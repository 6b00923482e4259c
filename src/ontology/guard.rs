//! Refuses RDF/XML whose DTD would make the parser expand entities without bound.
//!
//! oxrdfxml reads every `<!ENTITY name "value">` it finds in a DOCTYPE, stores
//! the value already expanded, and copies that expansion at each `&name;` in
//! text and attribute values. Nothing bounds either step: a ten-level "billion
//! laughs" DTD makes it try to allocate gigabytes, which aborts the process
//! rather than returning an error. So before the parser sees a document we
//! work out, from the bytes alone, how much text expansion would produce.
//!
//! The parser finds declarations by splitting the DOCTYPE text at every `<`
//! and reading each piece that starts with `!ENTITY`; it does not skip
//! comments or quoted literals. Rather than predict exactly which DOCTYPE
//! text it sees, we require that every `<!ENTITY` anywhere in the document is
//! a real declaration in the internal subset of the prolog's DOCTYPE, which
//! we parse properly (quotes, comments, processing instructions). The
//! parser's declarations are then a subset of ours with the same values, so
//! bounding ours bounds its work, whatever its tokenizer does.
//!
//! The cost we bound is what the parser materialises: each declared value
//! once, expanded (it does that at declaration time), plus the expansion at
//! every reference outside entity values. References are found the way
//! quick-xml's unescaper finds them (`&` up to the next `;`, unless another
//! `&` comes first). Every step is linear in the document and allocates only
//! per declaration, never per expanded byte.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::ops::Range;

use super::OntologyError;
use super::parse::Limits;

const ENTITY_OPEN: &[u8] = b"<!ENTITY";

/// Returns `Ok` when the parser may safely see `doc`.
pub(super) fn check(doc: &[u8], limits: &Limits) -> Result<(), OntologyError> {
    let markers = entity_markers(doc, limits.max_entities)?;
    if markers.is_empty() {
        // Without a declaration the parser knows only the predefined entities.
        return Ok(());
    }
    let decls = match prolog_doctype(doc) {
        Some(start) => internal_subset(doc, start)?,
        None => Vec::new(),
    };
    // Both lists are in document order and every declaration starts at a
    // marker, so the first mismatch is a marker that declares nothing to us.
    for (i, &at) in markers.iter().enumerate() {
        if decls.get(i).map(|d| d.start) != Some(at) {
            return Err(unsafe_dtd(format!(
                "'<!ENTITY' at line {} is not a declaration in the DOCTYPE's internal subset \
                 (it is in a comment, a literal or outside the DTD), but the RDF/XML parser \
                 would still read it as one",
                line_at(doc, at)
            )));
        }
    }
    let sizes = expanded_sizes(doc, &decls)?;
    let limit = u64::try_from(limits.max_entity_expansion).unwrap_or(u64::MAX);
    let mut total = sizes.iter().fold(0u64, |acc, &s| acc.saturating_add(s));
    if total <= limit {
        total = total.saturating_add(body_expansion(doc, &decls, &sizes, limit - total));
    }
    if total > limit {
        return Err(unsafe_dtd(format!(
            "expanding its entities would produce {} bytes of text, more than the limit of {} bytes",
            if total == u64::MAX {
                "more than 2^64".to_string()
            } else {
                total.to_string()
            },
            limits.max_entity_expansion
        )));
    }
    Ok(())
}

/// The 1-based line of byte `offset` (clamped to the document).
pub(super) fn line_at(doc: &[u8], offset: usize) -> u64 {
    let end = offset.min(doc.len());
    1 + doc[..end].iter().filter(|&&b| b == b'\n').count() as u64
}

fn unsafe_dtd(message: String) -> OntologyError {
    OntologyError::UnsafeDtd(message)
}

fn dtd_syntax(doc: &[u8], at: usize, message: &str) -> OntologyError {
    OntologyError::Syntax {
        format: "RDF/XML",
        message: format!("DTD: {message}"),
        line: Some(line_at(doc, at)),
        column: None,
    }
}

/// Positions of every `<!ENTITY` in `doc`, refusing more than `max`.
fn entity_markers(doc: &[u8], max: usize) -> Result<Vec<usize>, OntologyError> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(at) = find(doc, from, ENTITY_OPEN) {
        if out.len() == max {
            return Err(unsafe_dtd(format!(
                "the document has more than {max} entity declarations"
            )));
        }
        out.push(at);
        from = at + ENTITY_OPEN.len();
    }
    Ok(out)
}

/// One `<!ENTITY name "value">` of the internal subset.
struct Decl<'a> {
    /// Offset of its `<!ENTITY`.
    start: usize,
    name: &'a [u8],
    /// The bytes between the quotes.
    value: Range<usize>,
}

/// Where the prolog's `<!DOCTYPE` starts, if the document has one before its
/// first element. quick-xml accepts the keyword in any case, so we do too.
fn prolog_doctype(doc: &[u8]) -> Option<usize> {
    let mut i = if doc.starts_with(b"\xEF\xBB\xBF") {
        3
    } else {
        0
    };
    loop {
        i = skip_space(doc, i);
        let rest = &doc[i..];
        if rest.starts_with(b"<?") {
            i = find(doc, i + 2, b"?>")? + 2;
        } else if rest.starts_with(b"<!--") {
            i = find(doc, i + 4, b"-->")? + 3;
        } else if rest.len() >= 9 && rest[..9].eq_ignore_ascii_case(b"<!DOCTYPE") {
            return Some(i);
        } else {
            return None;
        }
    }
}

/// Parses the DOCTYPE starting at `start` and returns the entity
/// declarations of its internal subset, refusing parameter and external
/// entities. A DOCTYPE without an internal subset declares nothing.
fn internal_subset(doc: &[u8], start: usize) -> Result<Vec<Decl<'_>>, OntologyError> {
    let mut i = start + b"<!DOCTYPE".len();
    // Root name and optional external ID (SYSTEM/PUBLIC literals), which the
    // parser never fetches, up to the subset or the end of the DOCTYPE.
    loop {
        i = skip_space(doc, i);
        match doc.get(i) {
            None => return Err(dtd_syntax(doc, start, "unterminated <!DOCTYPE")),
            Some(b'>') => return Ok(Vec::new()),
            Some(b'[') => break,
            Some(&q @ (b'"' | b'\'')) => i = skip_literal(doc, i, q)?,
            Some(_) => {
                while i < doc.len() && !is_space(doc[i]) && !b"[>\"'".contains(&doc[i]) {
                    i += 1;
                }
            }
        }
    }
    i += 1;
    let mut decls = Vec::new();
    loop {
        i = skip_space(doc, i);
        let rest = &doc[i..];
        if rest.is_empty() {
            return Err(dtd_syntax(doc, start, "unterminated internal subset"));
        } else if rest[0] == b']' {
            i = skip_space(doc, i + 1);
            if doc.get(i) != Some(&b'>') {
                return Err(dtd_syntax(doc, i, "expected '>' after the internal subset"));
            }
            return Ok(decls);
        } else if rest[0] == b'%' {
            return Err(unsafe_dtd(format!(
                "parameter entity reference at line {} (parameter entities are not supported)",
                line_at(doc, i)
            )));
        } else if rest.starts_with(b"<!--") {
            i = find(doc, i + 4, b"-->")
                .ok_or_else(|| dtd_syntax(doc, i, "unterminated comment"))?
                + 3;
        } else if rest.starts_with(b"<?") {
            i = find(doc, i + 2, b"?>")
                .ok_or_else(|| dtd_syntax(doc, i, "unterminated processing instruction"))?
                + 2;
        } else if rest.starts_with(ENTITY_OPEN) {
            let (decl, end) = entity_decl(doc, i)?;
            decls.push(decl);
            i = end;
        } else if rest.starts_with(b"<!") {
            // ELEMENT, ATTLIST, NOTATION: nothing to expand, but their
            // literals may hold '>' or '<!ENTITY', so skip them quote-aware.
            i = skip_markup(doc, i)?;
        } else {
            return Err(dtd_syntax(doc, i, "unexpected text in the internal subset"));
        }
    }
}

/// Parses `<!ENTITY name "value">` at `start`; returns it and the offset after `>`.
fn entity_decl(doc: &[u8], start: usize) -> Result<(Decl<'_>, usize), OntologyError> {
    let line = || line_at(doc, start);
    let mut i = start + ENTITY_OPEN.len();
    if !doc.get(i).copied().is_some_and(is_space) {
        return Err(dtd_syntax(doc, start, "expected a space after '<!ENTITY'"));
    }
    i = skip_space(doc, i);
    if doc.get(i) == Some(&b'%') {
        return Err(unsafe_dtd(format!(
            "parameter entity declared at line {} (parameter entities are not supported)",
            line()
        )));
    }
    let name_start = i;
    while i < doc.len() && !is_space(doc[i]) && !b"\"'<>&;%".contains(&doc[i]) {
        i += 1;
    }
    let name = &doc[name_start..i];
    if name.is_empty() || !doc.get(i).copied().is_some_and(is_space) {
        return Err(dtd_syntax(
            doc,
            start,
            "expected an entity name and a space",
        ));
    }
    i = skip_space(doc, i);
    if doc[i..].starts_with(b"SYSTEM") || doc[i..].starts_with(b"PUBLIC") {
        return Err(unsafe_dtd(format!(
            "external entity '{}' declared at line {} (only internal entities are allowed)",
            String::from_utf8_lossy(name),
            line()
        )));
    }
    let quote = match doc.get(i) {
        Some(&q @ (b'"' | b'\'')) => q,
        _ => return Err(dtd_syntax(doc, start, "expected a quoted entity value")),
    };
    let end = skip_literal(doc, i, quote)?;
    let value = i + 1..end - 1;
    i = skip_space(doc, end);
    if doc.get(i) != Some(&b'>') {
        return Err(dtd_syntax(
            doc,
            start,
            "expected '>' after the entity value",
        ));
    }
    Ok((Decl { start, name, value }, i + 1))
}

/// Skips the quoted literal opening at `at`; returns the offset after the closing quote.
fn skip_literal(doc: &[u8], at: usize, quote: u8) -> Result<usize, OntologyError> {
    match doc[at + 1..].iter().position(|&b| b == quote) {
        Some(p) => Ok(at + 1 + p + 1),
        None => Err(dtd_syntax(doc, at, "unterminated quoted literal")),
    }
}

/// Skips a `<!...>` markup declaration, honouring quoted literals.
fn skip_markup(doc: &[u8], start: usize) -> Result<usize, OntologyError> {
    let mut i = start + 2;
    while i < doc.len() {
        match doc[i] {
            b'>' => return Ok(i + 1),
            q @ (b'"' | b'\'') => i = skip_literal(doc, i, q)?,
            _ => i += 1,
        }
    }
    Err(dtd_syntax(doc, start, "unterminated markup declaration"))
}

/// How an `&...;` reference resolves, with quick-xml's precedence.
enum Ref {
    /// Predefined (`&lt;` ...) or a character reference: never more bytes
    /// than the reference itself.
    Text,
    Entity(usize),
    /// The parser fails on these, so they expand to nothing.
    Undeclared,
}

/// The `&...;` references in `bytes[range]` as (start offset, raw length,
/// name), found the way quick-xml's unescaper finds them.
fn references(bytes: &[u8], range: Range<usize>) -> impl Iterator<Item = (usize, usize, &[u8])> {
    let end = range.end.min(bytes.len());
    let mut i = range.start.min(end);
    std::iter::from_fn(move || {
        loop {
            let amp = i + bytes[i..end].iter().position(|&b| b == b'&')?;
            let after = amp + 1;
            let stop = after
                + bytes[after..end]
                    .iter()
                    .position(|&b| b == b';' || b == b'&')?;
            if bytes[stop] == b'&' {
                i = stop;
                continue;
            }
            i = stop + 1;
            return Some((amp, stop + 1 - amp, &bytes[after..stop]));
        }
    })
}

fn is_predefined(name: &[u8]) -> bool {
    matches!(name, b"lt" | b"gt" | b"amp" | b"apos" | b"quot") || name.first() == Some(&b'#')
}

/// Expanded size of every declaration, in bytes, refusing duplicates,
/// references to undeclared entities and reference cycles.
fn expanded_sizes(doc: &[u8], decls: &[Decl<'_>]) -> Result<Vec<u64>, OntologyError> {
    let mut index: HashMap<&[u8], usize> = HashMap::with_capacity(decls.len());
    for (i, d) in decls.iter().enumerate() {
        match index.entry(d.name) {
            Entry::Vacant(e) => {
                e.insert(i);
            }
            // XML keeps the first declaration, oxrdfxml the last one
            // expanded against the earlier ones, which can double a value
            // per redeclaration; refuse rather than model that.
            Entry::Occupied(_) => {
                return Err(unsafe_dtd(format!(
                    "entity '{}' is declared twice (again at line {})",
                    String::from_utf8_lossy(d.name),
                    line_at(doc, d.start)
                )));
            }
        }
    }

    // Per declaration: bytes that are not entity references, and the
    // entities it references (with repeats).
    let mut own = vec![0u64; decls.len()];
    let mut edges: Vec<Vec<usize>> = vec![Vec::new(); decls.len()];
    for (i, d) in decls.iter().enumerate() {
        let mut literal = d.value.len() as u64;
        for (_, raw, name) in references(doc, d.value.clone()) {
            match resolve(&index, name) {
                Ref::Text => {}
                Ref::Entity(target) => {
                    literal = literal.saturating_sub(raw as u64);
                    edges[i].push(target);
                }
                Ref::Undeclared => {
                    return Err(unsafe_dtd(format!(
                        "entity '{}' (line {}) references the undeclared entity '{}'",
                        String::from_utf8_lossy(d.name),
                        line_at(doc, d.start),
                        String::from_utf8_lossy(name)
                    )));
                }
            }
        }
        own[i] = literal;
    }

    // Depth-first with an explicit stack, memoising each size, so deep
    // chains cannot overflow the call stack and each edge is followed once.
    #[derive(Clone, Copy, PartialEq)]
    enum State {
        New,
        Open,
        Done,
    }
    let mut state = vec![State::New; decls.len()];
    let mut size = vec![0u64; decls.len()];
    let mut stack: Vec<(usize, usize)> = Vec::new();
    for root in 0..decls.len() {
        if state[root] != State::New {
            continue;
        }
        state[root] = State::Open;
        stack.push((root, 0));
        while let Some(&mut (node, ref mut next)) = stack.last_mut() {
            if let Some(&target) = edges[node].get(*next) {
                *next += 1;
                match state[target] {
                    State::New => {
                        state[target] = State::Open;
                        stack.push((target, 0));
                    }
                    State::Open => {
                        let from = stack.iter().position(|&(n, _)| n == target).unwrap_or(0);
                        let mut names: Vec<String> = stack[from..]
                            .iter()
                            .map(|&(n, _)| String::from_utf8_lossy(decls[n].name).into_owned())
                            .collect();
                        names.push(String::from_utf8_lossy(decls[target].name).into_owned());
                        return Err(unsafe_dtd(format!(
                            "entities reference each other in a cycle: {}",
                            names.join(" -> ")
                        )));
                    }
                    State::Done => {}
                }
            } else {
                size[node] = edges[node]
                    .iter()
                    .fold(own[node], |acc, &t| acc.saturating_add(size[t]));
                state[node] = State::Done;
                stack.pop();
            }
        }
    }
    Ok(size)
}

fn resolve(index: &HashMap<&[u8], usize>, name: &[u8]) -> Ref {
    if is_predefined(name) {
        return Ref::Text;
    }
    match index.get(name) {
        Some(&i) => Ref::Entity(i),
        None => Ref::Undeclared,
    }
}

/// Bytes produced by expanding every reference outside entity values (the
/// parser expands references in text and attribute values; counting those in
/// comments and CDATA too only over-estimates). Stops counting once over
/// `budget`.
fn body_expansion(doc: &[u8], decls: &[Decl<'_>], sizes: &[u64], budget: u64) -> u64 {
    let index: HashMap<&[u8], usize> = decls.iter().enumerate().map(|(i, d)| (d.name, i)).collect();
    // Declarations are sorted by offset, so the values are disjoint ranges in order.
    let mut values = decls.iter().map(|d| d.value.clone()).peekable();
    let mut total = 0u64;
    for (at, _, name) in references(doc, 0..doc.len()) {
        while values.peek().is_some_and(|v| v.end <= at) {
            values.next();
        }
        if values.peek().is_some_and(|v| v.contains(&at)) {
            continue;
        }
        if let Ref::Entity(i) = resolve(&index, name) {
            total = total.saturating_add(sizes[i]);
            if total > budget {
                break;
            }
        }
    }
    total
}

fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n')
}

fn skip_space(doc: &[u8], mut i: usize) -> usize {
    while i < doc.len() && is_space(doc[i]) {
        i += 1;
    }
    i
}

/// First occurrence of `needle` in `doc` at or after `from`.
fn find(doc: &[u8], from: usize, needle: &[u8]) -> Option<usize> {
    let (&first, tail) = needle.split_first()?;
    let mut i = from;
    while i < doc.len() {
        let p = i + doc[i..].iter().position(|&b| b == first)?;
        if doc[p + 1..].starts_with(tail) {
            return Some(p);
        }
        i = p + 1;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits::default()
    }

    fn doc(dtd: &str, body: &str) -> String {
        format!(
            "<?xml version=\"1.0\"?>\n<!DOCTYPE rdf:RDF [\n{dtd}\n]>\n\
             <rdf:RDF xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\">{body}</rdf:RDF>\n"
        )
    }

    fn unsafe_message(text: &str) -> String {
        match check(text.as_bytes(), &limits()) {
            Err(OntologyError::UnsafeDtd(m)) => m,
            other => panic!("expected UnsafeDtd, got {other:?}"),
        }
    }

    fn billion_laughs() -> String {
        let mut dtd = String::from("<!ENTITY lol \"lol\">\n");
        for i in 1..10 {
            let prev = if i == 1 {
                "lol".to_string()
            } else {
                format!("lol{}", i - 1)
            };
            let refs = format!("&{prev};").repeat(10);
            dtd.push_str(&format!("<!ENTITY lol{i} \"{refs}\">\n"));
        }
        doc(&dtd, "<rdf:Description rdf:about=\"http://e/&lol9;\"/>")
    }

    #[test]
    fn billion_laughs_is_refused_quickly() {
        let started = std::time::Instant::now();
        let m = unsafe_message(&billion_laughs());
        assert!(m.contains("more than the limit"), "{m}");
        assert!(started.elapsed().as_secs() < 2);
    }

    #[test]
    fn billion_laughs_without_any_reference_is_refused() {
        // The parser expands each value when it reads the declaration.
        let text = billion_laughs().replace("&lol9;", "");
        assert!(unsafe_message(&text).contains("more than the limit"));
    }

    #[test]
    fn quadratic_blow_up_is_refused() {
        let big = "x".repeat(100_000);
        let body = "<rdf:Description rdf:about=\"http://e/a\"><rdf:value>&big;</rdf:value></rdf:Description>"
            .repeat(1_000);
        let text = doc(&format!("<!ENTITY big \"{big}\">"), &body);
        assert!(unsafe_message(&text).contains("more than the limit"));
        // The declaration itself counts once, then each reference.
        let small = Limits {
            max_entity_expansion: 1_000_000,
            ..Limits::default()
        };
        let few = doc(&format!("<!ENTITY big \"{big}\">"), &"&big;".repeat(9));
        assert!(check(few.as_bytes(), &small).is_ok());
        let many = doc(&format!("<!ENTITY big \"{big}\">"), &"&big;".repeat(10));
        assert!(check(many.as_bytes(), &small).is_err());
    }

    #[test]
    fn parameter_entities_are_refused() {
        let m = unsafe_message(&doc("<!ENTITY % pe \"<!ENTITY x 'y'>\">\n%pe;", ""));
        assert!(m.contains("parameter entity"), "{m}");
        let m = unsafe_message(&doc("<!ENTITY a \"b\">\n%pe;", ""));
        assert!(m.contains("parameter entity reference"), "{m}");
    }

    #[test]
    fn external_entities_are_refused() {
        let m = unsafe_message(&doc("<!ENTITY ext SYSTEM \"file:///etc/passwd\">", "&ext;"));
        assert!(m.contains("external entity 'ext'"), "{m}");
        let m = unsafe_message(&doc(
            "<!ENTITY ext PUBLIC \"-//X//Y\" \"http://example.org/x\">",
            "",
        ));
        assert!(m.contains("external entity"), "{m}");
    }

    #[test]
    fn cycles_and_undeclared_references_are_refused() {
        let m = unsafe_message(&doc("<!ENTITY a \"&b;\">\n<!ENTITY b \"x&a;\">", "&a;"));
        assert!(m.contains("cycle: a -> b -> a"), "{m}");
        let m = unsafe_message(&doc("<!ENTITY a \"&a;\">", ""));
        assert!(m.contains("cycle: a -> a"), "{m}");
        let m = unsafe_message(&doc("<!ENTITY a \"&nope;\">", ""));
        assert!(m.contains("undeclared entity 'nope'"), "{m}");
        let m = unsafe_message(&doc("<!ENTITY a \"x\">\n<!ENTITY a \"&a;&a;\">", ""));
        assert!(m.contains("declared twice"), "{m}");
    }

    #[test]
    fn too_many_declarations_are_refused() {
        let dtd: String = (0..1001)
            .map(|i| format!("<!ENTITY e{i} \"v\">\n"))
            .collect();
        assert!(unsafe_message(&doc(&dtd, "")).contains("more than 1000 entity declarations"));
        let dtd: String = (0..1000)
            .map(|i| format!("<!ENTITY e{i} \"v\">\n"))
            .collect();
        assert!(check(doc(&dtd, "").as_bytes(), &limits()).is_ok());
    }

    #[test]
    fn protege_entities_pass() {
        let dtd = r#"
    <!ENTITY owl "http://www.w3.org/2002/07/owl#" >
    <!ENTITY xsd "http://www.w3.org/2001/XMLSchema#" >
    <!ENTITY rdfs "http://www.w3.org/2000/01/rdf-schema#" >
    <!ENTITY apartment "http://apartment.owl#" >"#;
        let body = r#"<owl:Class rdf:about="&apartment;Apple"><rdfs:subClassOf rdf:resource="&apartment;Fruit"/></owl:Class>"#
            .repeat(10_000);
        assert!(check(doc(dtd, &body).as_bytes(), &limits()).is_ok());
    }

    #[test]
    fn predefined_and_character_references_pass() {
        let text = doc(
            "<!ENTITY a \"x &amp; y &#38; &#x26; &lt;&gt;&apos;&quot;\">",
            "&a; &amp; &#38; &#x26; &undeclared_in_body;",
        );
        assert!(check(text.as_bytes(), &limits()).is_ok());
    }

    #[test]
    fn quotes_comments_and_other_declarations_are_understood() {
        let dtd = r#"
    <!-- a comment with "quotes", 'apostrophes', > and <!ELEMENT -->
    <!ENTITY single 'He said "hi" > there'>
    <!ELEMENT x (#PCDATA)>
    <!ATTLIST x y CDATA "a > b">
    <?pi with > inside ?>
    <!ENTITY double "it's &single;">"#;
        assert!(check(doc(dtd, "&double;").as_bytes(), &limits()).is_ok());
    }

    #[test]
    fn declarations_hidden_from_the_dtd_parser_are_refused() {
        // oxrdfxml splits the DOCTYPE at '<' and would read all of these.
        for dtd in [
            "<!ENTITY a \"x\">\n<!-- <!ENTITY b \"&a;&a;\"> -->",
            "<!ENTITY a \"x\">\n<!ATTLIST x y CDATA '<!ENTITY b \"&a;&a;\">'>",
            "<!ENTITY a 'x <!ENTITY b \"y\">'>",
        ] {
            let m = unsafe_message(&doc(dtd, ""));
            assert!(m.contains("not a declaration"), "{dtd}: {m}");
        }
        // Declarations anywhere but the prolog's DOCTYPE.
        let late = "<rdf:RDF><!DOCTYPE x [<!ENTITY a \"b\">]></rdf:RDF>";
        assert!(unsafe_message(late).contains("not a declaration"));
        let second = format!(
            "{}<!DOCTYPE x [<!ENTITY z \"b\">]>",
            doc("<!ENTITY a \"b\">", "")
        );
        assert!(unsafe_message(&second).contains("not a declaration"));
    }

    #[test]
    fn doctypes_without_entities_pass() {
        for text in [
            "<!DOCTYPE rdf:RDF><rdf:RDF/>",
            "<!DOCTYPE rdf:RDF SYSTEM \"http://example.org/rdf.dtd\"><rdf:RDF/>",
            "<!DOCTYPE rdf:RDF PUBLIC '-//X//Y' 'x.dtd' []><rdf:RDF/>",
            "<?xml version=\"1.0\"?><!-- c --><!doctype rdf:RDF [ <!-- only a comment --> ]><rdf:RDF/>",
        ] {
            assert!(check(text.as_bytes(), &limits()).is_ok(), "{text}");
        }
        let with_entity = "<!DOCTYPE rdf:RDF SYSTEM \"x.dtd\" [<!ENTITY a 'b'>]><rdf:RDF/>";
        assert!(check(with_entity.as_bytes(), &limits()).is_ok());
    }

    #[test]
    fn malformed_dtds_are_syntax_errors_not_panics() {
        for dtd in [
            "<!ENTITY a \"unterminated>",
            "<!ENTITY>",
            "<!ENTITY a>",
            "<!ENTITY a \"b\" c>",
            "<!-- unterminated",
            "stray text",
            "<!ENTITY",
        ] {
            // The fast path skips documents without any declaration.
            let text = format!("<!DOCTYPE r [<!ENTITY ok \"v\">{dtd}");
            match check(text.as_bytes(), &limits()) {
                Err(OntologyError::Syntax { line: Some(1), .. }) => {}
                other => panic!("{dtd}: {other:?}"),
            }
        }
    }

    #[test]
    fn references_are_found_like_quick_xml() {
        let text = b"a &x; b & c &y; &&z; &#38;";
        let got: Vec<(usize, &[u8])> = references(text, 0..text.len())
            .map(|(at, _, name)| (at, name))
            .collect();
        let want: Vec<(usize, &[u8])> = vec![(2, b"x"), (12, b"y"), (17, b"z"), (21, b"#38")];
        assert_eq!(got, want);
        assert_eq!(line_at(b"a\nb\nc", 4), 3);
        assert_eq!(line_at(b"a\nb\nc", 99), 3);
    }
}
