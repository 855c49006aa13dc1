// import_table.cpp — the table of photographs (see import_table.h): CSV with a
// header row, or JSON (an array of objects, or an object with `samples`).
#include "capture/import_table.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ecoat/angles.h"
#include "ecoat/atomic_file.h"
#include "ecoat/capture.h"
#include "ecoat/text.h"

namespace ecoat {
namespace capture {

namespace fs = std::filesystem;

namespace {

std::string trim(std::string s)
{
    auto not_space = [](unsigned char c) { return !std::isspace(c); };
    s.erase(s.begin(), std::find_if(s.begin(), s.end(), not_space));
    s.erase(std::find_if(s.rbegin(), s.rend(), not_space).base(), s.end());
    return s;
}

// Splits one CSV line; double quotes protect commas ("" is a quote).
std::vector<std::string> split_csv(const std::string& line)
{
    std::vector<std::string> out;
    std::string cur;
    bool quoted = false;
    for (size_t k = 0; k < line.size(); ++k) {
        char c = line[k];
        if (quoted) {
            if (c == '"' && k + 1 < line.size() && line[k + 1] == '"')
                cur += '"', ++k;
            else if (c == '"')
                quoted = false;
            else
                cur += c;
        } else if (c == '"') {
            quoted = true;
        } else if (c == ',') {
            out.push_back(trim(cur));
            cur.clear();
        } else {
            cur += c;
        }
    }
    out.push_back(trim(cur));
    return out;
}

bool parse_number(const std::string& text, double& out)
{
    std::string t = trim(text);
    if (t.empty()) return false;
    const char* b = t.data();
    auto [p, ec] = std::from_chars(b, b + t.size(), out);
    return ec == std::errc() && p == b + t.size() && std::isfinite(out);
}

// A table is bounded: a BTF is 6,561 photos, and every row is matched
// against the plans (a million rows took 265 s and 700 MB to be refused).
constexpr size_t kMaxTableRows = 100000;

Result<Table> too_many_rows(const std::string& path)
{
    return Result<Table>::failure("table '" + path + "': more than " + std::to_string(kMaxTableRows) +
                                  " rows; a capture has at most a few thousand photos");
}

// Fields of one row by column name, then checked into a Row.
using Fields = std::map<std::string, std::string>;

Status make_row(const Table& table, const Fields& f, Row& row)
{
    const std::string at = table.where(row);
    auto get = [&](const char* name) -> const std::string* {
        auto it = f.find(name);
        return it == f.end() ? nullptr : &it->second;
    };
    const std::string* file = get("file");
    if (!file || trim(*file).empty()) return Status::failure(at + ": no file");
    if (const std::string shown = not_utf8(trim(*file)); !shown.empty())
        return Status::failure(at + ": the photo's name '" + shown +
                               "' is not UTF-8 text; rename the photo and its row");
    fs::path p(trim(*file));
    if (p.is_relative()) p = fs::path(table.path).parent_path() / p;
    row.file = p.lexically_normal().string();
    struct Angle {
        const char* name;
        double* value;
        bool elevation;
    } angles[] = {{"theta_i", &row.theta_i, true},
                  {"phi_i", &row.phi_i, false},
                  {"theta_v", &row.theta_v, true},
                  {"phi_v", &row.phi_v, false}};
    for (auto& a : angles) {
        const std::string* text = get(a.name);
        if (!text) return Status::failure(at + ": no " + a.name);
        if (!parse_number(*text, *a.value))
            return Status::failure(at + " (photo '" + row.file + "'): " + a.name + " '" + *text +
                                   "' is not a number");
        bool ok =
            a.elevation ? (*a.value >= 0.0 && *a.value <= 90.0) : (*a.value >= -360.0 && *a.value <= 360.0);
        if (!ok)
            return Status::failure(at + " (photo '" + row.file + "'): " + a.name + " = " + trim(*text) +
                                   " degrees is out of range " + (a.elevation ? "[0, 90]" : "[-360, 360]"));
    }
    row.phi_i = wrap_degrees(row.phi_i);
    row.phi_v = wrap_degrees(row.phi_v);
    if (const std::string* e = get("exposure"); e && !trim(*e).empty()) {
        if (!parse_number(*e, row.exposure) || !(row.exposure > 0.0))
            return Status::failure(at + " (photo '" + row.file + "'): exposure '" + *e +
                                   "' is not a positive number");
    }
    if (const std::string* c = get("corners"); c && !trim(*c).empty()) {
        std::string text = *c;
        std::replace(text.begin(), text.end(), ';', ' ');
        std::istringstream in(text);
        std::vector<double> v;
        std::string token;
        while (in >> token) {
            double x;
            if (!parse_number(token, x))
                return Status::failure(at + " (photo '" + row.file + "'): corners: '" + token +
                                       "' is not a number");
            v.push_back(x);
        }
        if (v.size() != 8)
            return Status::failure(at + " (photo '" + row.file +
                                   "'): corners: expected 8 numbers (x0 y0 .. x3 y3), got " +
                                   std::to_string(v.size()));
        for (int k = 0; k < 4; ++k) row.corners[k] = {v[2 * k], v[2 * k + 1]};
        row.has_corners = true;
    }
    return {};
}

std::string json_text(const nlohmann::json& v)
{
    if (v.is_string()) return v.get<std::string>();
    if (v.is_array()) {
        std::string s;
        for (const auto& x : v) s += json_text(x) + " ";
        return s;
    }
    return v.dump();
}

}  // namespace

Result<Table> read_table(const std::string& path)
{
    using R = Result<Table>;
    // Only a regular file: a FIFO would block the read for ever.
    if (std::string why = input_file_problem(path); !why.empty())
        return R::failure("cannot read table '" + path + "': " + why);
    errno = 0;
    std::ifstream in(path, std::ios::binary);
    if (!in)
        return R::failure("cannot read table '" + path +
                          "': " + (errno ? std::strerror(errno) : "it cannot be opened"));
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string text = ss.str();
    Table t;
    t.path = path;
    const size_t first = text.find_first_not_of(" \t\r\n");
    if (first != std::string::npos && (text[first] == '[' || text[first] == '{')) {
        nlohmann::json j;
        try {
            j = nlohmann::json::parse(text);
        } catch (const std::exception& e) {
            return R::failure("table '" + path + "': not valid JSON: " + error_text(e));
        }
        const nlohmann::json* rows = &j;
        if (j.is_object()) {
            if (!j.contains("samples") || !j["samples"].is_array())
                return R::failure("table '" + path + "': a JSON object needs a 'samples' array");
            rows = &j["samples"];
        }
        if (!rows->is_array()) return R::failure("table '" + path + "': expected an array of rows");
        int number = 0;
        for (const auto& r : *rows) {
            Row row;
            row.number = ++number;
            if (!r.is_object()) return R::failure(t.where(row) + ": not an object");
            Fields f;
            for (auto it = r.begin(); it != r.end(); ++it) {
                if (lower(it.key()) == "file" && !it.value().is_string())
                    return R::failure(t.where(row) + ": 'file' is " + it.value().dump() +
                                      ", not a photo's name (a string)");
                f[lower(it.key())] = json_text(it.value());
            }
            if (Status st = make_row(t, f, row); !st) return R::failure(st.error());
            t.rows.push_back(row);
            if (t.rows.size() > kMaxTableRows) return too_many_rows(path);
        }
    } else {
        std::istringstream lines(text);
        std::string line;
        std::vector<std::string> header;
        int number = 0;
        while (std::getline(lines, line)) {
            if (!line.empty() && line.back() == '\r') line.pop_back();
            if (trim(line).empty() || trim(line)[0] == '#') continue;
            auto cells = split_csv(line);
            if (header.empty()) {
                for (auto& c : cells) header.push_back(lower(c));
                if (std::find(header.begin(), header.end(), "file") == header.end())
                    return R::failure("table '" + path + "': the header row has no 'file' column (got '" +
                                      line + "')");
                continue;
            }
            Row row;
            row.number = ++number;
            if (cells.size() != header.size())
                return R::failure(t.where(row) + ": " + std::to_string(cells.size()) +
                                  " fields, the header has " + std::to_string(header.size()));
            Fields f;
            for (size_t k = 0; k < header.size(); ++k) f[header[k]] = cells[k];
            if (Status st = make_row(t, f, row); !st) return R::failure(st.error());
            t.rows.push_back(row);
            if (t.rows.size() > kMaxTableRows) return too_many_rows(path);
        }
    }
    if (t.rows.empty()) return R::failure("table '" + path + "': no rows");
    // The same light/camera pair twice with different files.
    std::map<std::array<long, 4>, const Row*> seen;
    for (const Row& r : t.rows) {
        // Keyed to 0.001 degrees; azimuths of a pole direction do not count.
        std::array<long, 4> key = {
            std::lround(r.theta_i * 1000), r.theta_i < 1e-3 ? 0 : std::lround(r.phi_i * 1000),
            std::lround(r.theta_v * 1000), r.theta_v < 1e-3 ? 0 : std::lround(r.phi_v * 1000)};
        auto [it, inserted] = seen.emplace(key, &r);
        if (!inserted && it->second->file != r.file)
            return R::failure(t.where(r) + " (photo '" + r.file + "'): the same light/camera pair as row " +
                              std::to_string(it->second->number) + " (photo '" + it->second->file +
                              "') with a different file");
    }
    return t;
}

}  // namespace capture

Result<std::vector<std::string>> table_files(const std::string& path)
{
    auto table = capture::read_table(path);
    if (!table) return Result<std::vector<std::string>>::failure(table.error());
    std::vector<std::string> files;
    for (const capture::Row& r : table->rows) files.push_back(r.file);
    return files;
}

}  // namespace ecoat
