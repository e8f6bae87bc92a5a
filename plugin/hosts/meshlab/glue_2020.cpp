// SPDX-License-Identifier: GPL-3.0-or-later
#include "glue_2020.h"
#include "symfilter_common.h"
#include "symfilter_params.h"

using namespace symfilter;

SymfilterPlugin::SymfilterPlugin()
{
    for (int i = 0; i < filterCount(); ++i) typeList << i;
    for (FilterIDType id : types()) actionList << new QAction(filterName(id), this);
}

QString SymfilterPlugin::pluginName() const { return "FilterSymfilter"; }
QString SymfilterPlugin::filterName(FilterIDType f) const { return filters()[f].label; }
QString SymfilterPlugin::filterInfo(FilterIDType f) const { return filters()[f].info; }

MeshFilterInterface::FilterClass SymfilterPlugin::getClass(QAction* a)
{
    return FilterClass(filters()[ID(a)].meshlab_class);
}

void SymfilterPlugin::initParameterSet(QAction* a, MeshModel&, RichParameterList& list)
{
    addParams<float>(list, filters()[ID(a)]);
}

bool SymfilterPlugin::applyFilter(QAction* a, MeshDocument& md, const RichParameterList& par, vcg::CallBackPos*)
{
    const SfFilter& f = filters()[ID(a)];
    Outcome out = run(f, paramArgs(par, f), md);
    for (const QString& line : out.log) Log("%s", qUtf8Printable(line));
    if (!out.ok) {
        // meshlabserver prints only "Problem with filter": say why on stderr too
        fprintf(stderr, "%s\n", qUtf8Printable(out.error));
        Log(GLLogStream::WARNING, "%s", qUtf8Printable(out.error));
        errorMessage = out.error;
        return false;
    }
    return true;
}
