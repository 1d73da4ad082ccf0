/* libFuzzer target: the command line's option parser. The input is split into words at newlines
 * (a NUL ends a word early); every command parses them through the option table (cli_next) and the common
 * options (--threads, --effect, --floating-base, the operand). Nothing is loaded or run. The help
 * and the messages it prints are silenced by libFuzzer's -close_fd_mask=3 (scripts/fuzz.sh). */
#include "../src/cli/cli.h"
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    enum { MAXW = 64 };
    char *text = malloc(size + 1);
    if (!text) return 0;
    memcpy(text, data, size);
    text[size] = 0;
    char *argv[MAXW + 2];
    int argc = 1;
    for (char *p = text; argc <= MAXW && p < text + size;) {
        argv[argc++] = p;
        p += strcspn(p, "\n");
        if (p < text + size) *p++ = 0;
    }
    argv[argc] = NULL;
    for (int k = 0; k < CLI_NCOMMANDS; k++) {
        argv[0] = (char *)cli_commands[k].name;
        cli_common c = {.cmd = cli_commands[k].id};
        cli_args a = {cli_commands[k].id, argc, argv, 0, NULL};
        for (int id; (id = cli_next(&a)) != OPT_END;) {
            if (id == OPT_EXIT || id == OPT_ERROR) break;
            if (cli_common_option(&c, &a, id) < 0) break;
            if (id > OPT_OPERAND && !a.value) {
                int takes = 0;
                for (int j = 0; j < cli_noptions; j++)
                    if (cli_options[j].id == id) takes = cli_options[j].arg != NULL;
                if (takes) abort(); /* an option that takes a value came back without one */
            }
        }
    }
    free(text);
    return 0;
}
