/**
 * @file status_table.hpp
 * @brief The table of names of a status enumeration, and its checks.
 *
 * Each status enumeration (Status in status.hpp, SimulationStatus in simulate.hpp) spells its
 * names once, in a constexpr StatusTable that lists every value in the order of the values.
 * Its name function reads the table through name_in(), its Python binding is a loop over the
 * table, and a static_assert of in_order() next to the table checks that it covers every
 * value once, in order.
 */
#ifndef BALLBEAM_STATUS_TABLE_HPP
#define BALLBEAM_STATUS_TABLE_HPP

#include <array>
#include <cstddef>

namespace ballbeam {

/// A status and its name in the Python API and the JSON output.
template <class Enum>
struct NamedStatus {
  Enum status;
  const char* name;
};

/// The names of every value of Enum, whose last value is Last, in the order of their values.
template <class Enum, Enum Last>
using StatusTable = std::array<NamedStatus<Enum>, static_cast<std::size_t>(Last) + 1>;

namespace detail {

/// Whether entry i of the table is the status of value i and has a name.
template <class Enum, std::size_t N>
constexpr bool in_order(const std::array<NamedStatus<Enum>, N>& table) {
  for (std::size_t i = 0; i < N; ++i) {
    if (static_cast<std::size_t>(table[i].status) != i || table[i].name == nullptr) return false;
  }
  return true;
}

/// The name of `status` in the table; "unknown" for a value outside it.
template <class Enum, std::size_t N>
constexpr const char* name_in(const std::array<NamedStatus<Enum>, N>& table, Enum status) {
  const auto i = static_cast<std::size_t>(status);
  return i < N ? table[i].name : "unknown";
}

}  // namespace detail
}  // namespace ballbeam

#endif  // BALLBEAM_STATUS_TABLE_HPP
