// Scene-token files (.dtt, docs/formats.md "Scene-token file (.dtt)"): the 64-byte header
// of host/token_header.h followed by grid_h·grid_w·channels values, row-major [i][j][c].
// Reading and writing whole files (host code: allocates).
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "host/token_header.h"

namespace dtrt {

// Validates the header and writes header + token_payload_bytes(header) bytes of `data`;
// with `provenance`, a version-3 file (the header marked so, the block after it).
// The file is written to "<path>.tmp" and renamed, so a reader never sees half a file.
Status write_token_file(const std::string& path, const TokenFileHeader& header, const void* data,
                        const TokenProvenance* provenance = nullptr);
// The bytes of such a file in memory (what write_token_file writes; the dataset shards and
// the Python package take these).
Status encode_token_file(const TokenFileHeader& header, const void* data, const TokenProvenance* provenance,
                         std::vector<uint8_t>* out);

// Parses a whole .dtt image in memory: header valid and the size exactly header + payload.
// expect_channels != 0 additionally requires that channel count (e.g. the model's c_tok).
// `data` may be null to check the header only. `provenance`, when given, receives the
// version-3 block (validated), or is reset (n_cams 0) for a version 1 or 2 file.
Status parse_token_file(const uint8_t* bytes, size_t size, TokenFileHeader* header,
                        std::vector<uint8_t>* data, uint32_t expect_channels = 0,
                        TokenProvenance* provenance = nullptr);
// Reads and parses a file (kIoError if it cannot be read).
Status read_token_file(const std::string& path, TokenFileHeader* header, std::vector<uint8_t>* data,
                       uint32_t expect_channels = 0, TokenProvenance* provenance = nullptr);

}  // namespace dtrt
