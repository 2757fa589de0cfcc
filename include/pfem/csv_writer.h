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
   * running simulation can be watched. While it grows it is called
   * `filename.part`; finish() renames it to `filename`, so a file under the
   * final name is always complete.
   */
  class CsvWriter
  {
  public:
    void
    open(const std::string &filename, const std::vector<std::string> &columns);

    /// Continue a file that open() started, cut back to its first `bytes`
    /// bytes (a restart). Accepts the file under either name.
    void
    reopen(const std::string              &filename,
           const std::vector<std::string> &columns,
           const unsigned long long        bytes);

    void
    write_row(const std::vector<double> &values);

    /// Bytes written so far.
    unsigned long long
    size();

    /// Close the file and give it its final name.
    void
    finish();

  private:
    std::string   filename;
    std::ofstream file;
    std::size_t   n_columns = 0;
  };

  /// `name,value` rows written in one go (to a temporary name, then renamed).
  void
  write_summary(const std::string                                      &filename,
                const std::vector<std::pair<std::string, std::string>> &rows);
} // namespace PFEM

#endif
