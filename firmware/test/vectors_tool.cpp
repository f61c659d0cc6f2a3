// vectors_tool - runs the C++ link codec over firmware/protocol/vectors.txt.
//
//   vectors_tool --check FILE   verify every vector; exit 1 on a mismatch
//   vectors_tool --dump FILE    one line per vector: "<line> ENC <sentence>|DEC <values>"
//                               or "<line> REJECT <code>", for the Python test
//   vectors_tool --table        the message table: "NAME field decimals unsigned"
//   vectors_tool --decode       batch decoder for the cross-decoder property test: one line
//                               of hex (the sentence's bytes) per input line, answered
//                               "OK NAME v1,v2,..." (values in canonical text) or "ERR <code>"
//                               (DecodeError), flushed after each blank input line
//
// Vector lines (see the file's header):  E|NAME|v1,v2,...|$SENTENCE*HHHH
//                                         D|reason|line-with-\xNN-escapes
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <string>
#include <vector>

#include "link_codec.h"

using namespace tr;

static std::vector<std::string> split(const std::string& s, char sep) {
    std::vector<std::string> out;
    size_t a = 0;
    for (;;) {
        size_t b = s.find(sep, a);
        out.push_back(s.substr(a, b == std::string::npos ? std::string::npos : b - a));
        if (b == std::string::npos) break;
        a = b + 1;
    }
    return out;
}

static std::string unescape(const std::string& s) {
    std::string o;
    for (size_t i = 0; i < s.size(); ++i) {
        if (s[i] == '\\' && i + 1 < s.size() && s[i + 1] == '\\') {
            o += '\\';
            ++i;
        } else if (s[i] == '\\' && i + 3 < s.size() && s[i + 1] == 'x') {
            o += (char)strtol(s.substr(i + 2, 2).c_str(), nullptr, 16);
            i += 3;
        } else {
            o += s[i];
        }
    }
    return o;
}

static int8_t find_msg(const std::string& name) {
    for (int8_t k = 0; k < MSG_COUNT; ++k)
        if (name == kMessages[k].name) return k;
    return MSG_NONE;
}

static std::string values_text(const Decoded& d) {
    std::string o;
    const MessageDef& m = kMessages[d.id];
    for (uint8_t i = 0; i < d.n; ++i) {
        char buf[16];
        size_t n = format_scaled(d.v[i], m.fields[i].decimals, m.fields[i].is_unsigned != 0, buf);
        if (i) o += ',';
        o.append(buf, n);
    }
    return o;
}

static int hex_nibble(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

// The decoder the firmware runs, over a pipe: no line-length limit on the
// input (the decoder itself must refuse over-long sentences).
static int decode_batch() {
    std::string in;
    int c;
    while ((c = getchar()) != EOF) {
        if (c != '\n') {
            in += (char)c;
            continue;
        }
        if (in.empty()) {  // end of a batch
            fflush(stdout);
            continue;
        }
        std::string bytes;
        for (size_t i = 0; i + 1 < in.size(); i += 2)
            bytes += (char)(hex_nibble(in[i]) * 16 + hex_nibble(in[i + 1]));
        in.clear();
        Decoded d;
        DecodeError e = decode(bytes.data(), bytes.size(), &d);
        if (e == DEC_OK)
            printf("OK %s %s\n", kMessages[d.id].name, values_text(d).c_str());
        else
            printf("ERR %d\n", (int)e);
    }
    fflush(stdout);
    return 0;
}

int main(int argc, char** argv) {
    if (argc >= 2 && !strcmp(argv[1], "--decode")) return decode_batch();
    if (argc >= 2 && !strcmp(argv[1], "--table")) {
        for (int k = 0; k < MSG_COUNT; ++k)
            for (int i = 0; i < kMessages[k].n_fields; ++i)
                printf("%s %s %d %d\n", kMessages[k].name, kMessages[k].fields[i].name,
                       kMessages[k].fields[i].decimals, kMessages[k].fields[i].is_unsigned);
        return 0;
    }
    if (argc < 3 || (strcmp(argv[1], "--check") && strcmp(argv[1], "--dump"))) {
        fprintf(stderr, "usage: vectors_tool --check|--dump FILE | --table | --decode\n");
        return 2;
    }
    bool dump = !strcmp(argv[1], "--dump");
    FILE* f = fopen(argv[2], "r");
    if (!f) {
        perror(argv[2]);
        return 2;
    }
    char raw[4096];
    int lineno = 0, n_ok = 0, n_bad = 0;
    while (fgets(raw, sizeof raw, f)) {
        ++lineno;
        std::string line(raw);
        while (!line.empty() && (line.back() == '\n' || line.back() == '\r')) line.pop_back();
        if (line.empty() || line[0] == '#') continue;
        std::vector<std::string> p = split(line, '|');
        if (p[0] == "E" && p.size() == 4) {
            int8_t id = find_msg(p[1]);
            std::vector<std::string> vals = split(p[2], ',');
            bool good = id != MSG_NONE && vals.size() == kMessages[id].n_fields;
            int32_t v[kMaxFields] = {0};
            for (size_t i = 0; good && i < vals.size(); ++i)
                good = parse_scaled(vals[i].data(), vals[i].size(), kMessages[id].fields[i].decimals,
                                    kMessages[id].fields[i].is_unsigned != 0, &v[i]);
            char out[kEncodeBufferBytes];
            size_t n = good ? encode(id, v, out, sizeof out) : 0;
            std::string produced(out, n);
            std::string expect = p[3] + "\r\n";
            Decoded d;
            DecodeError e = decode(expect.data(), expect.size(), &d);
            bool same = good && e == DEC_OK && d.id == id;
            for (uint8_t i = 0; same && i < d.n; ++i) same = d.v[i] == v[i];
            if (dump) {
                printf("%d ENC %s|DEC %s\n", lineno, n ? produced.substr(0, n - 2).c_str() : "ERROR",
                       e == DEC_OK ? values_text(d).c_str() : "REJECT");
            }
            if (produced == expect && same) {
                ++n_ok;
            } else {
                ++n_bad;
                fprintf(stderr, "line %d: produced %s decoded ok=%d\n", lineno, produced.c_str(),
                        (int)same);
            }
        } else if (p[0] == "D" && p.size() >= 3) {
            std::string body = p[2];
            for (size_t i = 3; i < p.size(); ++i) body += "|" + p[i];
            std::string bytes = unescape(body) + "\r\n";
            Decoded d;
            DecodeError e = decode(bytes.data(), bytes.size(), &d);
            if (dump) {
                if (e == DEC_OK)
                    printf("%d ACCEPT %s\n", lineno, values_text(d).c_str());
                else
                    printf("%d REJECT %d\n", lineno, (int)e);
            }
            if (e != DEC_OK) {
                ++n_ok;
            } else {
                ++n_bad;
                fprintf(stderr, "line %d: accepted a bad sentence\n", lineno);
            }
        } else {
            ++n_bad;
            fprintf(stderr, "line %d: malformed vector\n", lineno);
        }
    }
    fclose(f);
    if (!dump) printf("vectors: %d ok, %d failed\n", n_ok, n_bad);
    return n_bad ? 1 : 0;
}
