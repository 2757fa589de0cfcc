#ifndef pfem_csv_writer_h
#define pfem_csv_writer_h

#include <fstream>
#include <functional>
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

  /**
   * Write a whole file through `write`, into `filename.tmp`, and rename it to
   * `filename` once it is complete, so that a file under its final name is
   * never half-written. Throws InputError if the file cannot be written.
   */
  void
  write_atomically(const std::string                         &filename,
                   const std::function<void(std::ostream &)> &write,
                   const std::ios::openmode                   mode = std::ios::out);

  /// `name,value` rows written in one go (with write_atomically()).
  void
  write_summary(const std::string                                      &filename,
                const std::vector<std::pair<std::string, std::string>> &rows);
} // namespace PFEM

#endif
