// JsonWriter: a small streaming JSON writer for cvbar's line-oriented output
// (cvbar-pose --json prints one object per line). It inserts commas, escapes
// strings (UTF-8 passes through; control characters become \uXXXX) and writes
// non-finite numbers as null, so every line is valid JSON.
//
//   JsonWriter w;
//   w.BeginObject().Key("name").String("head").Key("position").Vec3(p).EndObject();
//   std::puts(w.str().c_str());  // {"name":"head","position":[0.100000,0.000000,0.800000]}
//
// Nesting must balance (a bug otherwise: CVBAR_CHECK in str()).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace cvbar {

class JsonWriter {
 public:
  JsonWriter& BeginObject();
  JsonWriter& EndObject();
  JsonWriter& BeginArray();
  JsonWriter& EndArray();
  JsonWriter& Key(std::string_view key);  // inside an object, before each value
  JsonWriter& String(std::string_view s);
  JsonWriter& Int(int64_t v);
  JsonWriter& Uint(uint64_t v);
  JsonWriter& Bool(bool v);
  JsonWriter& Null();
  // A value that is already JSON text (another writer's output), written as
  // it is; the caller vouches that it is one complete value.
  JsonWriter& Raw(std::string_view json);
  // printf format for one finite double (default 6 decimals: micrometres for
  // metres); NaN and infinities are written as null.
  JsonWriter& Double(double v, const char* format = "%.6f");
  // A double printed with up to 9 significant digits ("%.9g"), integers plain.
  JsonWriter& Number(double v);
  JsonWriter& Vec3(const Eigen::Vector3d& v);     // [x,y,z], %.6f
  JsonWriter& Quat(const Eigen::Quaterniond& q);  // [w,x,y,z], %.6f

  // The text written so far; nesting must be closed.
  const std::string& str() const;

 private:
  void BeforeValue();
  std::string out_;
  std::vector<bool> first_;  // per open container: no element written yet
  bool after_key_ = false;
};

// The JSON string literal for `s`, quotes included.
std::string JsonQuote(std::string_view s);

}  // namespace cvbar
