#pragma once
// What the stage life cycle (stage.cpp) shares with its option reader (stage_options.cpp) and its
// help and manual page (stage_help.cpp). Not for the stages themselves: they see stage.hpp.
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pipeline/stage/stage.hpp"

namespace lungmps::stage_detail {

// The options every stage has (--out, --params, --threads, ...).
std::vector<StageOption> common_options();
void print_help(const StageDef& def);
void print_man(const StageDef& def);
// Every stage option read by its type from the command line over the --params file's "options"
// (the command line wins): the effective options, null where an option has neither a value nor a
// default; `args` gains the options the file gave. Unknown names in the file's "options", wrong
// types and values out of range fail here, before anything is created.
nlohmann::json read_options(const StageDef& def, std::map<std::string, std::string>& args, const nlohmann::json& from_file,
                            const std::string& file);

}  // namespace lungmps::stage_detail
