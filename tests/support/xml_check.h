/*
 * A small well-formedness checker for the SVG output: elements balance and nest
 * (<a><b/></a>), attribute values are quoted, names are sane, entities are the five
 * XML ones or numeric, no '<' or raw '&' in text or attributes. Not a full XML parser
 * (no DTD, CDATA or processing instructions other than the <?xml ...?> declaration).
 */
#ifndef NBV_TEST_XML_CHECK_H
#define NBV_TEST_XML_CHECK_H

#include <stdbool.h>
#include <stddef.h>

/*
 * True when s[0..len) is one well-formed element (after an optional declaration and
 * comments). *n_elements (if not NULL) gets the number of elements.
 */
bool xml_check(const char *s, size_t len, size_t *n_elements);

/* Number of elements named tag (e.g. "circle") in a well-formed text. */
size_t xml_count(const char *s, size_t len, const char *tag);

#endif
