// The option table's own functions on a small struct: the range check and
// the markdown rows of the documentation.
#include "server/base/option_table.h"

#include <gtest/gtest.h>

#include <string>

namespace cvbar {

struct TableTestOptions {
  int count = 3;
  double gain = 0.5;
  bool on = true;
  std::string host = "localhost";
  std::string file;
};

template <>
const std::vector<OptionField<TableTestOptions>>& OptionFieldsOf() {
  using O = TableTestOptions;
  static const std::vector<OptionField<O>> f = {
      {"count", &O::count, {1, 8, "frames"}, kFileOnly, "how many"},
      {"gain", &O::gain, {0, 1, "", true}, kRuntime, "a | b"},
      {"on", &O::on, kBool, kRuntime, "switch"},
      {"host", &O::host, kText, kFileOnly, "where"},
      {"file", &O::file, kText, kFileOnly, "empty: none"},
  };
  return f;
}

namespace {

TEST(OptionTable, MarkdownRowsHaveDefaultUnitRangeRuntimeAndEscapedHelp) {
  TableTestOptions d;
  d.count = 5;  // the defaults given, not the struct's own
  EXPECT_EQ(OptionFieldsMarkdown("sec.", d),
            "| `sec.count` | 5 | frames | [1, 8] |  | how many |\n"
            "| `sec.gain` | 0.5 |  | (0, 1] | yes | a \\| b |\n"
            "| `sec.on` | true |  | bool | yes | switch |\n"
            "| `sec.host` | `localhost` |  | text |  | where |\n"
            "| `sec.file` |  |  | text |  | empty: none |\n");
  EXPECT_EQ(std::string(kOptionTableMarkdownHeader).substr(0, 26), "| key | default | unit | r");
}

TEST(OptionTable, CheckNamesTheFieldAndItsRange) {
  TableTestOptions o;
  EXPECT_TRUE(CheckOptionFields("sec", o).ok());
  o.host = "";  // strings have no range
  EXPECT_TRUE(CheckOptionFields("sec", o).ok());
  o.gain = 0;
  EXPECT_EQ(CheckOptionFields("sec", o).message(), "sec.gain: must be in (0, 1], not 0");
}

}  // namespace
}  // namespace cvbar
