/**
 * @file ipopt_journal.hpp
 * @brief Ipopt journals of the collocation solver (private to cpp/src): the verbose log on a
 *        std::ostream, and the derivative checker's findings counted in memory.
 *
 * Ipopt's Journalist hands each message to every journal that accepts its category and level
 * (IpJournalist.hpp); a journal is attached with app->Jnlst()->AddJournal(...) before
 * IpoptApplication::Initialize. Ipopt calls a journal from inside OptimizeTNLP, so these never
 * let an exception escape into it: the first one is kept, the journal ignores what follows,
 * and the caller rethrows it with rethrow_if_failed() once OptimizeTNLP has returned.
 */
#ifndef BALLBEAM_SRC_IPOPT_JOURNAL_HPP
#define BALLBEAM_SRC_IPOPT_JOURNAL_HPP

#include <coin/IpJournalist.hpp>

#include <cstdarg>
#include <exception>
#include <ostream>
#include <string>

namespace ballbeam::ipopt {

/// A journal that receives each of Ipopt's messages as formatted text.
class TextJournal : public Ipopt::Journal {
 public:
  TextJournal(const std::string& name, Ipopt::EJournalLevel default_level)
      : Ipopt::Journal(name, default_level) {}

  /// Rethrow the first exception a message or a flush raised, if any.
  void rethrow_if_failed() const;

 protected:
  /// One message, formatted; may throw (the exception is kept, see above).
  virtual void write(Ipopt::EJournalCategory category, Ipopt::EJournalLevel level,
                     const std::string& text) = 0;
  virtual void flush() {}

 private:
  void PrintImpl(Ipopt::EJournalCategory category, Ipopt::EJournalLevel level,
                 const char* str) override;
  void PrintfImpl(Ipopt::EJournalCategory category, Ipopt::EJournalLevel level, const char* pformat,
                  va_list ap) override;
  void FlushBufferImpl() override;

  template <class Body>
  void guard(Body&& body) noexcept;

  std::exception_ptr error_;
};

/**
 * @brief Ipopt's log on a stream, e.g. std::cerr for the verbose collocation solve.
 *
 * It accepts what Ipopt's own file journal would at print level `level`: every category at
 * that level but the debug one (J_DBG), which Ipopt's file journals switch off too.
 */
class OstreamJournal : public TextJournal {
 public:
  OstreamJournal(std::ostream& os, Ipopt::EJournalLevel level);

 private:
  void write(Ipopt::EJournalCategory, Ipopt::EJournalLevel, const std::string& text) override;
  void flush() override;

  std::ostream& os_;
};

/**
 * @brief The derivative checker's findings, counted without a log.
 *
 * Ipopt 3.11's derivative checker (TNLPAdapter::CheckDerivatives) reports its count only as
 * text and its API returns whether the check could run, not what it found. Every entry it
 * flags is one message of category J_NLP at level J_WARNING whose first character is its
 * flag '*' (" " for an entry printed without being flagged, which derivative_test_print_all
 * "no" never prints); this journal accepts J_NLP up to J_WARNING only and counts those.
 */
class DerivativeCheckJournal : public TextJournal {
 public:
  DerivativeCheckJournal();

  /// Entries the checker flagged so far.
  int flagged() const { return flagged_; }

 private:
  void write(Ipopt::EJournalCategory category, Ipopt::EJournalLevel level,
             const std::string& text) override;

  int flagged_ = 0;
};

}  // namespace ballbeam::ipopt

#endif  // BALLBEAM_SRC_IPOPT_JOURNAL_HPP
