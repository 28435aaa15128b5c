#include "ipopt_journal.hpp"

#include <cstdio>
#include <vector>

#include "ballbeam/error.hpp"

namespace ballbeam::ipopt {
namespace {

/// printf's formatting of one message, whatever its length (Ipopt's own StreamJournal
/// formats into a fixed 32 KiB buffer with vsprintf).
std::string format(const char* pformat, va_list ap) {
  va_list measure;
  va_copy(measure, ap);
  const int length = std::vsnprintf(nullptr, 0, pformat, measure);
  va_end(measure);
  if (length < 0) {
    throw Error("cannot format an Ipopt message with format '" + std::string(pformat) + "'");
  }
  std::vector<char> buffer(static_cast<std::size_t>(length) + 1);
  std::vsnprintf(buffer.data(), buffer.size(), pformat, ap);
  return std::string(buffer.data(), static_cast<std::size_t>(length));
}

}  // namespace

template <class Body>
void TextJournal::guard(Body&& body) noexcept {
  if (error_) return;  // the caller learns of the first failure; later messages would be torn
  try {
    body();
  } catch (...) {
    error_ = std::current_exception();
  }
}

void TextJournal::rethrow_if_failed() const {
  if (error_) std::rethrow_exception(error_);
}

void TextJournal::PrintImpl(Ipopt::EJournalCategory category, Ipopt::EJournalLevel level,
                            const char* str) {
  guard([&] { write(category, level, std::string(str)); });
}

void TextJournal::PrintfImpl(Ipopt::EJournalCategory category, Ipopt::EJournalLevel level,
                             const char* pformat, va_list ap) {
  guard([&] { write(category, level, format(pformat, ap)); });
}

void TextJournal::FlushBufferImpl() {
  guard([&] { flush(); });
}

OstreamJournal::OstreamJournal(std::ostream& os, Ipopt::EJournalLevel level)
    : TextJournal("ballbeam-log", level), os_(os) {
  SetPrintLevel(Ipopt::J_DBG, Ipopt::J_NONE);
}

void OstreamJournal::write(Ipopt::EJournalCategory, Ipopt::EJournalLevel, const std::string& text) {
  os_ << text;
}

void OstreamJournal::flush() {
  os_.flush();
}

DerivativeCheckJournal::DerivativeCheckJournal()
    : TextJournal("ballbeam-derivative-check", Ipopt::J_NONE) {
  SetPrintLevel(Ipopt::J_NLP, Ipopt::J_WARNING);
}

void DerivativeCheckJournal::write(Ipopt::EJournalCategory category, Ipopt::EJournalLevel level,
                                   const std::string& text) {
  if (category == Ipopt::J_NLP && level == Ipopt::J_WARNING && !text.empty() && text[0] == '*') {
    ++flagged_;
  }
}

}  // namespace ballbeam::ipopt
