#ifndef pfem_csv_writer_h
#define pfem_csv_writer_h

#include <fstream>
#include <string>
#include <utility>
#include <vector>

namespace PFEM
{
  /**
   * A CSV file with a header row, written row by row and flushed so that a
   * running simulation can be watched.
   */
  class CsvWriter
  {
  public:
    void
    open(const std::string &filename, const std::vector<std::string> &columns);

    void
    write_row(const std::vector<double> &values);

  private:
    std::ofstream file;
    std::size_t   n_columns = 0;
  };

  /// `name,value` rows written in one go (to a temporary name, then renamed).
  void
  write_summary(const std::string                                      &filename,
                const std::vector<std::pair<std::string, std::string>> &rows);
} // namespace PFEM

#endif
