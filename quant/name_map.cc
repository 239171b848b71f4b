#include "quant/name_map.h"

#include <fnmatch.h>
#include <unistd.h>

#include <cctype>
#include <fstream>
#include <sstream>

#include "host/regular_file.h"

namespace dtrt {

namespace {

std::string trim(const std::string& s) {
  size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return s.substr(a, b - a);
}

bool starts_with(const std::string& s, const std::string& p) { return s.compare(0, p.size(), p) == 0; }

// Recursive-descent parser of one EXPR.
class ExprParser {
 public:
  explicit ExprParser(const std::string& s) : s_(s) {}

  bool parse(MapExpr* out, std::string* err) {
    if (!expr(out, err, false)) return false;
    skip();
    if (pos_ != s_.size()) return fail(err, "unexpected '" + s_.substr(pos_) + "'");
    return true;
  }

 private:
  bool expr(MapExpr* out, std::string* err, bool in_cat) {
    skip();
    const size_t start = pos_;
    while (pos_ < s_.size() && s_[pos_] != '(' && s_[pos_] != ')' && s_[pos_] != ',' &&
           !std::isspace(static_cast<unsigned char>(s_[pos_])))
      ++pos_;
    const std::string word = s_.substr(start, pos_ - start);
    if (word.empty()) return fail(err, "expected a tensor name or cat(...), t(...), resample_pos(...)");
    skip();
    if (pos_ < s_.size() && s_[pos_] == '(') return call(word, out, err);
    if (word == "zeros") {
      if (!in_cat) return fail(err, "'zeros' is only allowed inside cat(...)");
      out->kind = MapExpr::Kind::kZeros;
      return true;
    }
    out->kind = MapExpr::Kind::kName;
    out->name = word;
    return true;
  }

  bool call(const std::string& fn, MapExpr* out, std::string* err) {
    if (fn == "cat") out->kind = MapExpr::Kind::kCat;
    else if (fn == "t") out->kind = MapExpr::Kind::kTranspose;
    else if (fn == "resample_pos") out->kind = MapExpr::Kind::kResamplePos;
    else return fail(err, "unknown function '" + fn + "' (cat, t, resample_pos)");
    ++pos_;  // '('
    for (;;) {
      MapExpr arg;
      if (!expr(&arg, err, out->kind == MapExpr::Kind::kCat)) return false;
      out->args.push_back(arg);
      skip();
      if (pos_ < s_.size() && s_[pos_] == ',') {
        ++pos_;
        continue;
      }
      if (pos_ < s_.size() && s_[pos_] == ')') {
        ++pos_;
        break;
      }
      return fail(err, "expected ',' or ')' in " + fn + "(...)");
    }
    if (out->kind != MapExpr::Kind::kCat && out->args.size() != 1) return fail(err, fn + "(...) takes one argument");
    int zeros = 0;
    for (const MapExpr& a : out->args) zeros += a.kind == MapExpr::Kind::kZeros;
    if (zeros > 1) return fail(err, "cat(...) may hold one 'zeros' at most");
    return true;
  }

  void skip() {
    while (pos_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[pos_]))) ++pos_;
  }
  static bool fail(std::string* err, const std::string& m) {
    *err = m;
    return false;
  }

  const std::string& s_;
  size_t pos_ = 0;
};

// Splits a pattern at its {x} captures.
bool compile_pattern(const std::string& pattern, MapRule* r, std::string* err) {
  r->literal.assign(1, "");
  for (size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] == '}') return (*err = "'}' without '{'"), false;
    if (pattern[i] != '{') {
      r->literal.back() += pattern[i];
      continue;
    }
    const size_t close = pattern.find('}', i);
    if (close == std::string::npos || close == i + 1) return (*err = "'{' without a name and '}'"), false;
    r->captures.push_back(pattern.substr(i + 1, close - i - 1));
    r->literal.push_back("");
    i = close;
  }
  return true;
}

// Do the {x} references of an expression all name captures of the rule?
bool references_ok(const MapExpr& e, const MapRule& r, std::string* err) {
  for (const MapExpr& a : e.args)
    if (!references_ok(a, r, err)) return false;
  for (size_t i = e.name.find('{'); i != std::string::npos; i = e.name.find('{', i + 1)) {
    const size_t close = e.name.find('}', i);
    const std::string c = close == std::string::npos ? "" : e.name.substr(i + 1, close - i - 1);
    bool known = false;
    for (const std::string& k : r.captures) known = known || k == c;
    if (!known) return (*err = "'{" + c + "}' is not captured by the left side"), false;
  }
  return true;
}

Status parse_rule(const std::string& line, MapRule* r, std::string* err_out) {
  const size_t eq = line.find('=');
  const std::string ours = trim(line.substr(0, eq)), rhs = trim(line.substr(eq + 1));
  std::string err;
  if (ours.empty() || ours.find(' ') != std::string::npos) err = "the left side must be one tensor-name pattern";
  else if (!compile_pattern(ours, r, &err)) {}
  else if (!ExprParser(rhs).parse(&r->expr, &err)) {}
  else if (!references_ok(r->expr, *r, &err)) {}
  r->ours = ours;
  *err_out = err;
  return err.empty() ? Status::Ok() : make_status(StatusCode::kInvalidArgument, "%s", err.c_str());
}

// Matches name[at..] against literal[k], capture k, literal[k+1], ... (captures: [^.]+).
bool match_from(const MapRule& r, const std::string& name, size_t at, size_t k, std::vector<std::string>* v) {
  const std::string& lit = r.literal[k];
  if (name.compare(at, lit.size(), lit) != 0) return false;
  at += lit.size();
  if (k == r.captures.size()) return at == name.size();
  for (size_t end = at + 1; end <= name.size() && name[end - 1] != '.'; ++end) {
    (*v)[k] = name.substr(at, end - at);
    if (match_from(r, name, end, k + 1, v)) return true;
  }
  return false;
}

}  // namespace

Status parse_name_map(const std::string& text, const std::string& origin, NameMap* out) {
  *out = NameMap();
  out->origin = origin;
  std::istringstream in(text);
  std::string raw;
  for (int lineno = 1; std::getline(in, raw); ++lineno) {
    const std::string line = trim(raw.substr(0, raw.find('#')));
    if (line.empty()) continue;
    std::istringstream words(line);
    std::string kw, a, b, extra;
    words >> kw >> a >> b >> extra;
    auto bad = [&](const std::string& why) {
      return make_status(StatusCode::kInvalidArgument, "%s line %d: %s: '%s'", origin.c_str(), lineno, why.c_str(),
                         line.c_str());
    };
    if (kw == "strip" || kw == "ignore") {
      if (a.empty() || !b.empty()) return bad(kw + " takes one argument");
      if (kw == "strip") out->renames.emplace_back(a, "");
      else out->ignores.push_back(a);
    } else if (kw == "rename") {
      if (b.empty() || !extra.empty()) return bad("rename takes FROM TO");
      out->renames.emplace_back(a, b);
    } else if (line.find('=') != std::string::npos) {
      MapRule r;
      std::string err;
      if (!parse_rule(line, &r, &err).ok()) return bad(err);
      r.line = lineno;
      r.text = line;
      out->rules.push_back(r);
    } else {
      return bad("want 'strip PREFIX', 'rename FROM TO', 'ignore GLOB' or 'OURS = EXPR'");
    }
  }
  return Status::Ok();
}

const char* shipped_map_text(const std::string& name) {
  for (int i = 0; i < kNumShippedMaps; ++i)
    if (name == kShippedMaps[i].name) return kShippedMaps[i].text;
  return nullptr;
}

std::string shipped_map_names() {
  std::string s;
  for (int i = 0; i < kNumShippedMaps; ++i) s += (i ? ", " : "") + std::string(kShippedMaps[i].name);
  return s;
}

Status load_name_map(const std::string& file_or_name, NameMap* out) {
  // A path that exists is a map file (and must be a readable regular file); else a shipped map's name.
  if (::access(file_or_name.c_str(), F_OK) == 0) {
    std::string text;
    DTRT_RETURN_IF_ERROR(read_regular_file(file_or_name, &text));
    return parse_name_map(text, "map file " + file_or_name, out);
  }
  if (const char* text = shipped_map_text(file_or_name))
    return parse_name_map(text, "map '" + file_or_name + "'", out);
  return make_status(StatusCode::kIoError, "--map %s: no such file, and not a shipped map (%s)", file_or_name.c_str(),
                     shipped_map_names().c_str());
}

const MapRule* match_rule(const NameMap& map, const std::string& ours, std::vector<std::string>* values) {
  for (const MapRule& r : map.rules) {
    values->assign(r.captures.size(), "");
    if (match_from(r, ours, 0, 0, values)) return &r;
  }
  values->clear();
  return nullptr;
}

std::string substitute(const std::string& name, const MapRule& rule, const std::vector<std::string>& values) {
  std::string out;
  for (size_t i = 0; i < name.size(); ++i) {
    const size_t close = name[i] == '{' ? name.find('}', i) : std::string::npos;
    if (close == std::string::npos) {
      out += name[i];
      continue;
    }
    const std::string c = name.substr(i + 1, close - i - 1);
    for (size_t k = 0; k < rule.captures.size(); ++k)
      if (rule.captures[k] == c) out += values[k];
    i = close;
  }
  return out;
}

std::string rename_source(const NameMap& map, const std::string& n) {
  std::string name = n;
  for (int pass = 0; pass < 2; ++pass)  // the strips, then the renames; the first that applies of each
    for (const auto& fr : map.renames) {
      if (fr.second.empty() != (pass == 0) || !starts_with(name, fr.first)) continue;
      name = fr.second + name.substr(fr.first.size());
      break;
    }
  return name;
}

bool is_ignored(const NameMap& map, const std::string& name) {
  for (const std::string& g : map.ignores)
    if (fnmatch(g.c_str(), name.c_str(), 0) == 0) return true;
  return false;
}

}  // namespace dtrt
